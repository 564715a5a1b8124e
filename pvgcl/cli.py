"""The ``pvgcl`` command line.

::

    pvgcl demo [-o OUT_DIR]                 vectorize the built-in astronaut portrait
    pvgcl vectorize in.png -o out.pvg [...] photo -> .pvg (see --help)
    pvgcl batch INPUT... -o OUTDIR [...]    many photos -> .pvg files (resumable, parallel)
    pvgcl render in.pvg -o out.png [--levels base+top] [--scale 2] [--device 0:0]
    pvgcl info in.pvg                       size, primitive counts, DC pixel ratio
    pvgcl svg in.pvg -o out.svg             base curves and middle regions as SVG
    pvgcl metric ref.png test.png [...]     FLIP / IS-FLIP / IS-FLIP-ct / SSIM / KL / Hellinger
    pvgcl transfer in.pvg ref.(pvg|png) -o out.pvg   semantic colour transfer
    pvgcl recolor in.pvg --part hair --color C -o out.pvg   recolour one part
    pvgcl devices                           OpenCL platforms and devices
    pvgcl bench [--device all|P:D ...]      compare devices: render, FLIP, vectorize, kernels
    pvgcl deform in.pvg --move x0,y0:x1,y1 -o out.pvg   move handles, deform around them
    pvgcl smile in.pvg 0.5 -o out.pvg       lift the mouth corners
    pvgcl landmarks in.pvg                  named facial points
    pvgcl light in.pvg --list | -o out.pvg [--scale K] [--move DX,DY] [--add X,Y,RX,RY]   lights
    pvgcl retouch in.pvg 0 -o out.pvg       fine details off (0.5: softened)

Errors print one line (``pvgcl: error: …``) and exit with status 2.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import time

from ._validate import MEMORY_ENV, check_not_input
from .errors import PVGError

EXIT_ERROR = 2


def _add_device(parser):
    parser.add_argument("--device", default=None,
                        help="OpenCL device: 'P:D' index from `pvgcl devices`, 'gpu', 'cpu' or part "
                             "of a device name (default: PYOPENCL_CTX, else first GPU, else CPU)")


def cmd_devices(args):
    from .device import describe, get_context, list_devices
    default = get_context(None).device
    for index, platform, dev in list_devices():
        star = "*" if dev.int_ptr == default.int_ptr else " "
        print(f"{star} {index}  {describe(dev)}")
    print("(* = default device; choose another with --device P:D or PYOPENCL_CTX=P:D)")


def cmd_render(args):
    from .io.images import write_image
    from .io.pvgfile import load
    from .renderer import Renderer
    check_not_input(args.output, [args.input])
    pvg = load(args.input)
    start = time.perf_counter()
    renderer = Renderer(pvg, device=args.device)
    image = renderer.render(levels=args.levels, scale=args.scale)
    elapsed = time.perf_counter() - start
    write_image(args.output, image)
    if args.verbose:
        print(f"rendered {image.shape[1]}×{image.shape[0]} ({args.levels or 'all levels'}) "
              f"in {elapsed:.3f} s on {renderer.ctx.name}")


def info_lines(pvg, path=None):
    """The lines `pvgcl info` prints for a PVG."""
    from .rasterize import rasterize_base
    mask, _ = rasterize_base(pvg)
    counts = pvg.counts()
    lines = []
    if path is not None:
        from .io.pvgfile import level_bytes
        sizes = level_bytes(path)
        lines.append(f"file:      {path} ({os.path.getsize(path) / 1024:.1f} KiB: "
                     + ", ".join(f"{level} {n / 1024:.1f} KiB" for level, n in sizes.items())
                     + ")")
    lines += [
        f"size:      {pvg.width}×{pvg.height}",
        f"base:      {counts['dc']} diffusion curves ({counts['dc_in_mask']} in the DC mask), "
        f"{mask.sum()} DC pixels = {100 * mask.mean():.2f}% of the image",
        f"middle:    {counts['hpr']} highlight regions, {counts['spr']} shadow regions",
    ]
    top = []
    for name in ("fine", "residual"):
        field = pvg.fields.get(name)
        if field is None:
            top.append(f"{name}: absent")
        else:
            top.append(f"{name}: {'on' if field.enabled else 'off'} ×{field.coefficient:g}")
    lines.append("top:       " + ", ".join(top))
    labels = {}
    for c in pvg.curves:
        labels[c.label or "unlabelled"] = labels.get(c.label or "unlabelled", 0) + 1
    if labels:
        lines.append("labels:    " + ", ".join(f"{k} {v}" for k, v in sorted(labels.items())))
    return lines


def cmd_info(args):
    from .io.pvgfile import load
    pvg = load(args.input)
    print("\n".join(info_lines(pvg, args.input)))


def cmd_svg(args):
    from .io.pvgfile import load
    from .io.svg import export_svg
    check_not_input(args.output, [args.input])
    pvg = load(args.input)
    background = None
    if args.background:
        from .renderer import render
        background = render(pvg, levels=args.background, device=args.device)
    export_svg(pvg, args.output, background=background)


def cmd_demo(args):
    """Vectorize scikit-image's astronaut portrait with previews and timings."""
    from skimage import data
    from .vectorization.cli import vectorize_command
    os.makedirs(args.output, exist_ok=True)
    source = os.path.join(args.output, "astronaut.png")
    from .io.images import write_image
    write_image(source, data.astronaut())
    ns = argparse.Namespace(input=source, output=os.path.join(args.output, "astronaut.pvg"),
                            retouched=None, parsing=None, edge_model=None,
                            preview=args.output, timings=True, device=args.device)
    vectorize_command(ns)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``pvgcl`` parser: with ``command``, of the built-in sub-commands
    and that one (:data:`SUBCOMMAND_MODULES`); without, of all of them."""
    parser = argparse.ArgumentParser(prog="pvgcl", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("devices", help="list OpenCL platforms and devices")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("render", help="render a .pvg to a PNG")
    p.add_argument("input", help=".pvg file")
    p.add_argument("-o", "--output", required=True, help="output PNG")
    p.add_argument("--levels", default=None,
                   help="levels to render: base, middle, top, all or kinds dc,hpr,spr,fpr,rpr "
                        "joined by + or , (default all)")
    p.add_argument("--scale", type=float, default=1.0, help="resolution factor (default 1)")
    p.add_argument("-v", "--verbose", action="store_true", help="print size, time and device")
    _add_device(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("info", help="summarise a .pvg")
    p.add_argument("input", help=".pvg file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("svg", help="export base curves and middle regions as SVG")
    p.add_argument("input", help=".pvg file")
    p.add_argument("-o", "--output", required=True, help="output SVG")
    p.add_argument("--background", default=None, metavar="LEVELS",
                   help="underlay a render of these levels (e.g. base)")
    _add_device(p)
    p.set_defaults(func=cmd_svg)

    p = sub.add_parser("demo", help="vectorize the built-in astronaut portrait (skimage.data)")
    p.add_argument("-o", "--output", default="demo_out", help="output folder (default demo_out)")
    _add_device(p)
    p.set_defaults(func=cmd_demo)

    for names, module, adders in SUBCOMMAND_MODULES:
        if command is None or command in names:
            owner = importlib.import_module(module, __package__)
            for adder in adders:
                getattr(owner, adder)(sub)
    return parser


#: The sub-commands other modules register: (their names, the module, its
#: functions that add them).  Importing them imports their packages (OpenCL,
#: the pipeline, every edit): a command line builds only its own.
SUBCOMMAND_MODULES = (
    (("vectorize",), ".vectorization.cli", ("add_vectorize_parser",)),
    (("metric",), ".metrics.cli", ("add_metric_parser",)),
    (("bench",), ".benchmark.cli", ("add_bench_parser",)),
    (("transfer", "recolor"), ".edit.cli", ("add_transfer_parser", "add_recolor_parser")),
    (("batch",), ".dataset.cli", ("add_batch_parser",)),
    (("deform", "smile", "landmarks"), ".edit.deform_cli", ("add_deform_parsers",)),
    (("light", "retouch"), ".edit.light_cli", ("add_light_parsers",)),
)


def _command(argv) -> str | None:
    """The sub-command ``argv`` names when another module registers it, else
    None (a built-in command, help or a mistake: every parser is built)."""
    first = next((a for a in argv if not a.startswith("-")), None) if argv else None
    if argv and argv[0] != first:         # an option before the command (--help)
        return None
    return first if any(first in names for names, _, _ in SUBCOMMAND_MODULES) else None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command(argv)).parse_args(argv)
    try:
        result = args.func(args)
    except KeyboardInterrupt:
        print("pvgcl: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - every failure ends in one line
        print(f"pvgcl: error: {error_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    return int(result or 0)


def error_line(exc: BaseException) -> str:
    """The one line the CLI prints for ``exc``: the message of a pvgcl error or
    an OS error, else the kind of failure and its first line."""
    try:
        text = str(exc).strip()
    except Exception:  # noqa: BLE001 - e.g. an int too long to print
        text = ""
    first = text.splitlines()[0] if text else ""
    if isinstance(exc, (PVGError, OSError)):
        return first or type(exc).__name__
    if isinstance(exc, MemoryError):
        return (f"out of memory{f' ({first})' if first else ''}; {MEMORY_ENV} bounds "
                "what a job may plan to use")
    if isinstance(exc, RecursionError):
        return "input nested too deeply"
    return f"unexpected {type(exc).__name__}" + (f": {first}" if first else "")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
