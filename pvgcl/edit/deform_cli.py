"""``pvgcl deform``, ``pvgcl smile`` and ``pvgcl landmarks``: geometry edits from the command line.

::

    pvgcl deform in.pvg --move x0,y0:x1,y1 [--move …] -o out.pvg [--render out.png]
                 [--stiffness S] [--radius R] [--drop-fine] [--residual-model m.onnx]
    pvgcl smile in.pvg 0.5 -o out.pvg [--render out.png] [--detector yunet.onnx]
    pvgcl landmarks in.pvg [--detector yunet.onnx]

Errors raise :class:`pvgcl.PVGError` with a one-line message, which
:func:`pvgcl.cli.main` prints as ``pvgcl: error: …`` (exit status 2).
Outputs are written atomically.
"""
from __future__ import annotations

from ..errors import InputError


def parse_move(text: str):
    """``"x0,y0:x1,y1"`` → ``((x0, y0), (x1, y1))``."""
    try:
        src, dst = text.split(":")
        (x0, y0), (x1, y1) = (tuple(float(v) for v in part.split(",")) for part in (src, dst))
    except ValueError:
        raise InputError(f"--move takes x0,y0:x1,y1 (pixels), got {text!r}") from None
    return (x0, y0), (x1, y1)


def _add_outputs(p, required=True):
    p.add_argument("-o", "--output", required=required, default=None, help="output .pvg file")
    p.add_argument("--render", default=None, metavar="PNG", help="also render the result here")


def _add_deform_options(p):
    p.add_argument("--stiffness", type=float, default=0.0,
                   help="thin-plate smoothing ≥ 0 (default 0: handles land exactly)")
    p.add_argument("--radius", type=float, default=None,
                   help="fade distance in pixels around the handles (default: from the image "
                        "and the motion)")
    p.add_argument("--drop-fine", action="store_true",
                   help="drop the fine-detail field instead of warping it")
    p.add_argument("--residual-model", default=None, metavar="ONNX",
                   help="generate the residual field from the deformed curves with this model")


def add_deform_parsers(subparsers):
    """Register ``deform``, ``smile`` and ``landmarks`` on an argparse sub-parser set."""
    p = subparsers.add_parser("deform", help="move handles and deform the PVG around them")
    p.add_argument("input", help=".pvg file")
    p.add_argument("--move", action="append", required=True, metavar="X0,Y0:X1,Y1",
                   help="a handle from (x0, y0) to (x1, y1), pixels; repeat for more")
    _add_outputs(p)
    _add_deform_options(p)
    p.set_defaults(func=deform_command)

    p = subparsers.add_parser("smile", help="lift the mouth corners (negative: frown)")
    p.add_argument("input", help=".pvg file")
    p.add_argument("amount", type=float, help="about 0-1 (0.5: corners up by 6%% of the mouth)")
    _add_outputs(p)
    p.add_argument("--detector", default=None, metavar="ONNX",
                   help="YuNet face detector for PVGs without labelled lip curves")
    _add_deform_options(p)
    p.set_defaults(func=smile_command)

    p = subparsers.add_parser("landmarks", help="print the named facial points of a PVG")
    p.add_argument("input", help=".pvg file")
    p.add_argument("--detector", default=None, metavar="ONNX",
                   help="YuNet face detector for parts without labelled curves")
    p.set_defaults(func=landmarks_command)


def _options(args):
    return {"stiffness": args.stiffness, "radius": args.radius,
            "fine": "drop" if args.drop_fine else "warp", "residual_model": args.residual_model}


def _write(args, pvg):
    from .._validate import check_not_input
    from ..io.pvgfile import save
    check_not_input(args.output, [args.input])
    if args.render:
        check_not_input(args.render, [args.input, args.output])
    save(pvg, args.output)
    if args.render:
        from ..io.images import write_image
        from ..renderer import render
        write_image(args.render, render(pvg))


def deform_command(args) -> int:
    from ..io.pvgfile import load
    from .deform import deform
    moves = [parse_move(m) for m in args.move]
    pvg = load(args.input)
    out = deform(pvg, [m[0] for m in moves], [m[1] for m in moves], **_options(args))
    _write(args, out)
    return 0


def smile_command(args) -> int:
    from ..io.pvgfile import load
    from .expression import smile
    pvg = load(args.input)
    _write(args, smile(pvg, args.amount, detector=args.detector, **_options(args)))
    return 0


def landmarks_command(args) -> int:
    from ..io.pvgfile import load
    from .landmarks import LANDMARK_NAMES, landmarks
    found = landmarks(load(args.input), detector=args.detector)
    for name in LANDMARK_NAMES:
        if name in found:
            x, y = found[name]
            print(f"{name:18s} {x:8.1f} {y:8.1f}  ({found.source[name]})")
    return 0
