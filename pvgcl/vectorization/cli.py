"""``pvgcl vectorize``: photo → ``.pvg`` from the command line.

::

    pvgcl vectorize in.png -o out.pvg [--retouched r.png] [--parsing p.png]
                    [--edge-model m.onnx] [--preview out_dir] [--timings] [--device D]

Errors raise :class:`pvgcl.PVGError` (or ``OSError``) with a one-line
message; :func:`pvgcl.cli.main` prints it as ``pvgcl: error: …`` and exits
with status 2.  The ``.pvg`` is written atomically by :func:`pvgcl.save`, so
a failure never leaves a partial file behind.
"""
from __future__ import annotations

import os
import sys

from .._validate import check_existing, check_not_input
from ..errors import InputError


def add_vectorize_parser(subparsers):
    """Register the ``vectorize`` sub-command on an argparse sub-parser set."""
    p = subparsers.add_parser(
        "vectorize", help="vectorize a portrait photo into a hierarchical PVG",
        description="Vectorize a portrait into diffusion curves (base), highlight/shadow "
                    "regions (middle) and fine-detail/residual fields (top).")
    p.add_argument("input", help="portrait image (PNG, JPEG, TIFF, WebP)")
    p.add_argument("-o", "--output", required=True, help="output .pvg file")
    p.add_argument("--retouched", default=None, metavar="IMAGE",
                   help="a retouched version of the portrait, same size (default: automatic "
                        "retouch)")
    p.add_argument("--parsing", default=None, metavar="LABELS",
                   help="CelebAMask-HQ face-parsing label map, ids 0-18, any size (default: "
                        "built-in parser, pvgcl.parse_face)")
    p.add_argument("--edge-model", dest="edge_model", default=None, metavar="ONNX",
                   help="ONNX edge network for the DC mask")
    p.add_argument("--preview", default=None, metavar="DIR",
                   help="write the Fig. 1/Fig. 4 panels and a labelled contact sheet here")
    p.add_argument("--timings", action="store_true", help="print the time of every stage")
    p.add_argument("--device", default=None,
                   help="OpenCL device: 'P:D' index from `pvgcl devices`, 'gpu', 'cpu' or part "
                        "of a device name (default: PYOPENCL_CTX, else first GPU, else CPU)")
    p.set_defaults(func=vectorize_command)
    return p


def vectorize_command(args) -> int:
    """Run ``pvgcl vectorize`` for parsed ``args``; returns the exit status (0)."""
    import time

    from .. import save
    from .pipeline import Vectorizer

    output = str(args.output)
    if not output.lower().endswith(".pvg"):
        raise InputError(f"output {output!r} must end in .pvg")
    folder = os.path.dirname(os.path.abspath(output))
    if not os.path.isdir(folder):
        raise InputError(f"cannot write {output!r}: folder {folder!r} does not exist")
    check_existing(args.edge_model, "edge model")
    inputs = [args.input, args.retouched, args.parsing, args.edge_model]
    check_not_input(output, inputs)
    if args.preview is not None:
        from .preview import check_preview_folder
        check_preview_folder(args.preview, inputs)
    start = time.perf_counter()
    vec = Vectorizer(device=getattr(args, "device", None), edge_model=args.edge_model)
    want = args.preview is not None
    result = vec.run(args.input, retouched=args.retouched, parsing=args.parsing,
                     return_intermediates=want)
    pvg, inter = result if want else (result, None)
    save(pvg, output)
    total = time.perf_counter() - start
    counts = pvg.counts()
    print(f"{output}: {pvg.width}×{pvg.height}, {counts['dc']} curves "
          f"({100 * pvg.metadata['vectorizer']['dc_pixel_ratio']:.2f}% DC pixels), "
          f"{counts['hpr']} hPR, {counts['spr']} sPR, fields fine+residual")
    if args.timings:
        for name, seconds in vec.timings.items():
            if name != "total":
                print(f"  {name:<13}{seconds:8.3f} s")
        print(f"  {'pipeline':<13}{vec.timings['total']:8.3f} s on {vec.ctx.name}")
        print(f"  {'with save':<13}{total:8.3f} s")
    if want:
        from .preview import write_previews
        t = time.perf_counter()
        written = write_previews(pvg, inter.image, args.preview, intermediates=inter,
                                 device=vec.ctx)
        if args.timings:
            print(f"  {'previews':<13}{time.perf_counter() - t:8.3f} s")
        print(f"previews: {len(written) - 1} panels and {written['contact_sheet']}")
    sys.stdout.flush()
    return 0
