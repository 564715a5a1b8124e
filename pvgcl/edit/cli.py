"""``pvgcl transfer`` and ``pvgcl recolor``: semantic colour edits of a .pvg.

::

    pvgcl transfer in.pvg reference.(pvg|png|jpg) -o out.pvg [--parts hair,skin]
                   [--strength 0.8] [--lightness 0.5 | hair=1,skin=0.3] [--render out.png] [--device D]
    pvgcl recolor in.pvg --part hair --color '#6b3a2a' -o out.pvg [--keep-lightness]
                  [--render out.png] [--device D]

Warnings (a part absent from either PVG) print as ``pvgcl: warning: …``.
"""
from __future__ import annotations

import os
import warnings

from ..errors import InputError


def _check_output(path, suffix=".pvg"):
    out = str(path)
    if not out.lower().endswith(suffix):
        raise InputError(f"output {out!r} must end in {suffix}")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise InputError(f"cannot write {out!r}: folder {folder!r} does not exist")
    return out


def _finish(pvg, args):
    from ..io.pvgfile import save
    save(pvg, args.output)
    print(f"{args.output}: {pvg.width}×{pvg.height}, {len(pvg.curves)} curves")
    if args.render:
        from ..io.images import write_image
        from ..renderer import render
        write_image(args.render, render(pvg, device=args.device))
        print(f"rendered {args.render}")
    return 0


def _run_warning_lines(fn, *a, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*a, **kw)
    for w in caught:
        print(f"pvgcl: warning: {w.message}", flush=True)
    return result


def transfer_command(args) -> int:
    from ..io.pvgfile import load
    from .transfer import transfer_colors
    _check_output(args.output)
    if args.render:
        _check_output(args.render, ".png")
    pvg = load(args.input)
    if not os.path.isfile(args.reference):
        raise InputError(f"reference {args.reference!r} does not exist")
    vectorizer = None
    if args.reference.lower().endswith(".pvg"):
        reference = load(args.reference)
    else:
        from ..vectorization import Vectorizer
        reference, vectorizer = args.reference, Vectorizer(device=args.device)
    out = _run_warning_lines(transfer_colors, pvg, reference, parts=args.parts,
                             strength=args.strength, vectorizer=vectorizer,
                             lightness=args.lightness, device=args.device)
    return _finish(out, args)


def recolor_command(args) -> int:
    from ..io.pvgfile import load
    from .recolor import parse_color, recolor
    _check_output(args.output)
    if args.render:
        _check_output(args.render, ".png")
    parse_color(args.color)                  # a bad colour fails before any loading
    pvg = load(args.input)
    out = recolor(pvg, args.part, color=args.color, lightness=not args.keep_lightness)
    return _finish(out, args)


def _common(p):
    p.add_argument("-o", "--output", required=True, help="output .pvg")
    p.add_argument("--render", default=None, metavar="OUT.png", help="also render the result")
    p.add_argument("--device", default=None,
                   help="OpenCL device: 'P:D' index from `pvgcl devices`, 'gpu', 'cpu' or part "
                        "of a device name")


def add_transfer_parser(subparsers):
    """Register ``pvgcl transfer``."""
    from .transfer import LIGHTNESS_SHARE
    p = subparsers.add_parser(
        "transfer", help="semantic colour transfer from a reference portrait",
        description="Move each semantic part's curve colours to the reference's colours (OMT "
                    "in CIE Lab), keeping the light and detail of the input.")
    p.add_argument("input", help="input .pvg")
    p.add_argument("reference", help="reference .pvg, or a portrait image (vectorized first)")
    p.add_argument("--parts", default=None,
                   help="comma-separated parts, e.g. hair,skin,background (default: every part but the background)")
    p.add_argument("--strength", type=float, default=1.0,
                   help="0 (no change) to 1 (full transfer; default)")
    p.add_argument("--lightness", default=LIGHTNESS_SHARE,
                   help="share of each part's mean lightness shift applied: 0 keeps the input's "
                        "lightness, 1 takes the reference's; one number, or per part, e.g. "
                        f"hair=1,skin=0.3 (parts not named, and the default: {LIGHTNESS_SHARE})")
    _common(p)
    p.set_defaults(func=transfer_command)
    return p


def add_recolor_parser(subparsers):
    """Register ``pvgcl recolor``."""
    p = subparsers.add_parser(
        "recolor", help="recolour one semantic part (e.g. the hair), keeping its shading",
        description="Shift the hue and chroma (and lightness) of one part's curve colours to a "
                    "colour; the part's own light and detail stay.")
    p.add_argument("input", help="input .pvg")
    p.add_argument("--part", required=True, help="the part: hair, lip, skin, eye, brow, …")
    p.add_argument("--color", required=True, help="'#rrggbb', '#rgb' or 'r,g,b' in [0, 1]")
    p.add_argument("--keep-lightness", action="store_true",
                   help="change hue and chroma only, keep the part's lightness")
    _common(p)
    p.set_defaults(func=recolor_command)
    return p
