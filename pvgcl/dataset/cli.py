"""``pvgcl batch``: vectorize a dataset from the command line.

::

    pvgcl batch INPUT... -o OUTDIR [--workers N | --scheduler ADDRESS|local]
                [--overwrite] [--retouched-dir DIR] [--parsing-dir DIR]
                [--edge-model M] [--device D] [--quality Q] [--render LEVELS] [--quiet]

Exit status: 0 when every image was vectorized (or already done), 1 when
some failed (see ``OUTDIR/report.jsonl``), 2 for a usage error (one line
``pvgcl: error: …``), 130 after Ctrl-C (outputs written so far are whole;
the same command resumes).
"""
from __future__ import annotations

import sys

#: Exit status when some images failed.
EXIT_SOME_FAILED = 1


def add_batch_parser(subparsers):
    """Register the ``batch`` sub-command."""
    p = subparsers.add_parser(
        "batch", help="vectorize many portraits into a folder (resumable, parallel)",
        description="Vectorize every image of the inputs (files, folders searched recursively, "
                    "globs, @list.txt) into OUTDIR, mirroring their relative paths as .pvg files. "
                    "Outputs that are already whole are kept (resume); failures are recorded "
                    "in OUTDIR/report.jsonl and never stop the run. Exit status 0 when all "
                    "succeeded, 1 when some failed.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="file, folder, glob or @list.txt")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="output folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: one per CPU core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask distributed scheduler at ADDRESS, or 'local' to "
                            "start a LocalCluster (its size: --local-workers)")
    p.add_argument("--local-workers", dest="local_workers", type=int, default=None, metavar="N",
                   help="workers of the LocalCluster for --scheduler local (default: one per core)")
    p.add_argument("--overwrite", action="store_true", help="redo images whose output exists")
    p.add_argument("--retouched-dir", dest="retouched_dir", default=None, metavar="DIR",
                   help="folder parallel to the inputs with per-image retouched versions")
    p.add_argument("--parsing-dir", dest="parsing_dir", default=None, metavar="DIR",
                   help="folder parallel to the inputs with per-image CelebAMask-HQ label maps")
    p.add_argument("--edge-model", dest="edge_model", default=None, metavar="ONNX",
                   help="ONNX edge network for the DC mask")
    p.add_argument("--quality", type=int, default=90, metavar="Q",
                   help="WebP quality 1-100 of the fine/residual split in the .pvg (100: "
                        "lossless; base+top is lossless at any quality; default 90)")
    p.add_argument("--render", default=None, metavar="LEVELS",
                   help="also write a PNG render of these levels beside each .pvg")
    p.add_argument("--device", default=None, help="OpenCL device, as for pvgcl vectorize")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=batch_command)
    return p


def batch_command(args) -> int:
    """Run ``pvgcl batch``; returns the exit status."""
    from .._validate import check_existing
    from ..errors import InputError
    from . import vectorize_dataset
    from .report import summary_lines
    if args.quality is not None and not 1 <= args.quality <= 100:
        raise InputError(f"--quality must be from 1 to 100, got {args.quality}")
    if args.render:
        from ..rasterize import parse_levels
        parse_levels(args.render)
    check_existing(args.edge_model, "edge model")
    check_existing(args.retouched_dir, "folder", folder=True)
    check_existing(args.parsing_dir, "folder", folder=True)
    workers = args.local_workers if args.scheduler else args.workers
    summary = vectorize_dataset(
        args.inputs, args.output, workers=workers, scheduler=args.scheduler,
        overwrite=args.overwrite, retouched_dir=args.retouched_dir, parsing_dir=args.parsing_dir,
        device=args.device, edge_model=args.edge_model, quality=args.quality, render=args.render,
        progress=False if args.quiet else None)
    if not args.quiet:
        print("\n".join(summary_lines(summary)), file=sys.stderr)
    return EXIT_SOME_FAILED if summary["counts"]["failed"] else 0
