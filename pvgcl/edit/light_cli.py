"""``pvgcl light`` and ``pvgcl retouch``: the paper's light and detail edits from the command line.

::

    pvgcl light in.pvg --list
    pvgcl light in.pvg -o out.pvg [--kind highlight|shadow] [--part skin] [--at X,Y] [--index 0,3]
                [--scale K] [--move DX,DY] [--render out.png]
    pvgcl light in.pvg -o out.pvg --add X,Y,RX,RY [--kind shadow] [--peak 0.1] [--feather F]
    pvgcl retouch in.pvg K -o out.pvg [--render out.png]

``--kind``, ``--part``, ``--at`` and ``--index`` pick the lights that
``--scale`` and ``--move`` edit (all of them when none is given); ``--add``
paints a new soft light instead.  ``retouch`` sets the fine-detail field's
coefficient (Table 1: 0 removes the fine details, 0.5 softens them).
Errors raise :class:`pvgcl.PVGError` with a one-line message; outputs are
written atomically.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..region import DEFAULT_AMPLITUDE, shadow_amplitude
from .deform_cli import _add_outputs, _write

#: Vertices of the ellipse ``--add`` paints.
ELLIPSE_VERTICES = 32
#: A new shadow's default darkening: this share of the colour at its centre.
DEFAULT_SHADE = 0.2


def parse_numbers(text: str, count: int, option: str, what: str) -> tuple:
    """``"a,b,…"`` → ``count`` floats, or an InputError naming ``option``."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(np.isfinite(values)):
        raise InputError(f"{option} takes {what}, got {text!r}")
    return values


def parse_indices(text: str) -> list:
    """``"0,3"`` → ``[0, 3]``, or an InputError."""
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"--index takes light numbers from --list, e.g. 0,3, got {text!r}") from None


def light_lines(pvg) -> list:
    """One line per light of ``pvg``: number, kind, part, centre, peak change
    (luma, colour units) and falloff."""
    from ..vectorization.skin_light import LUMA
    lines = []
    for i, region in enumerate(pvg.regions):
        x, y = np.asarray(region.polygon).mean(axis=0)
        if region.profile == "soft":
            strength = f"peak {float(np.asarray(region.amplitude) @ LUMA):+.3f}"
            falloff = f"feather {region.feather:6.1f} px"
        else:
            strength = f"P {float(np.mean(region.laplacian)):+.1f}"
            falloff = "mesa"
        lines.append(f"{i:3d}  {region.kind:9s} {region.label or '-':6s} at {x:7.1f} {y:7.1f}  "
                     f"{strength}  {falloff}  opacity {region.opacity:g}")
    return lines


def select_lights(pvg, kind=None, part=None, at=None, indices=None) -> list:
    """The lights of ``pvg`` that match every filter given (all of them when
    none is), or an InputError naming the filters that matched nothing."""
    chosen = list(pvg.regions_by(kind=kind, label=part))
    if at is not None:
        reach = pvg.regions_at(*at)
        chosen = [r for r in chosen if any(r is q for q in reach)]
    if indices is not None:
        count = len(pvg.regions)
        bad = [i for i in indices if not 0 <= i < count]
        if bad:
            raise InputError(f"--index {bad[0]}: the PVG has {count} lights (numbers 0–{count - 1}; "
                             "see --list)")
        picked = [pvg.regions[i] for i in indices]
        chosen = [r for r in chosen if any(r is q for q in picked)]
    if not chosen:
        said = ", ".join(f"{name} {value}" for name, value in
                         (("--kind", kind), ("--part", part),
                          ("--at", None if at is None else f"{at[0]:g},{at[1]:g}"),
                          ("--index", None if indices is None else ",".join(map(str, indices))))
                         if value is not None)
        raise InputError(f"no light matches {said or 'anything'} (see pvgcl light IN --list)")
    return chosen


def ellipse(x, y, rx, ry) -> np.ndarray:
    """An :data:`ELLIPSE_VERTICES`-gon of centre ``(x, y)`` and semi-axes ``rx``, ``ry``."""
    t = np.linspace(0, 2 * np.pi, ELLIPSE_VERTICES, endpoint=False)
    return np.c_[x + rx * np.cos(t), y + ry * np.sin(t)]


def _colour_at(pvg, x, y, radius) -> np.ndarray:
    """The rendered colour around ``(x, y)``: the mean within ``radius / 2``
    pixels (clipped to the image), what a new shadow there darkens."""
    from ..renderer import render
    image = render(pvg)
    h, w = image.shape[:2]
    r = max(1, int(round(radius / 2)))
    cx, cy = int(round(np.clip(x, 0, w - 1))), int(round(np.clip(y, 0, h - 1)))
    window = image[max(0, cy - r):cy + r + 1, max(0, cx - r):cx + r + 1]
    return window.reshape(-1, 3).mean(axis=0)


def light_command(args) -> int:
    from ..io.pvgfile import load
    pvg = load(args.input)
    if args.list:
        lines = light_lines(pvg)
        print("\n".join(lines) if lines else "no lights")
        return 0
    if args.output is None:
        raise InputError("give -o OUT.pvg for the edited PVG (or --list to see the lights)")
    editing = args.scale is not None or args.move is not None
    if args.add is None and not editing:
        raise InputError("nothing to do: give --scale K, --move DX,DY or --add X,Y,RX,RY")
    if args.add is not None and editing:
        raise InputError("--add paints a new light; --scale and --move edit existing ones: "
                         "run them one at a time")
    if args.add is not None:
        x, y, rx, ry = parse_numbers(args.add, 4, "--add", "X,Y,RX,RY (pixels)")
        if rx <= 0 or ry <= 0:
            raise InputError(f"--add: the semi-axes RX, RY must be > 0, got {rx:g}, {ry:g}")
        kind = args.kind or "highlight"
        if kind == "highlight":
            amplitude = DEFAULT_AMPLITUDE if args.peak is None else args.peak
        else:
            share = DEFAULT_SHADE if args.peak is None else args.peak
            if not 0 < share <= 1:
                raise InputError(f"--peak of a shadow is the share of the colour it takes away "
                                 f"at its centre, in (0, 1]; got {share:g}")
            amplitude = shadow_amplitude(share, _colour_at(pvg, x, y, min(rx, ry)))
        pvg.add_region(ellipse(x, y, rx, ry), kind=kind, amplitude=amplitude,
                       feather=args.feather, label=args.part)
    else:
        if args.peak is not None or args.feather is not None:
            raise InputError("--peak and --feather go with --add")
        at = None if args.at is None else parse_numbers(args.at, 2, "--at", "X,Y (pixels)")
        indices = None if args.index is None else parse_indices(args.index)
        offset = None if args.move is None else parse_numbers(args.move, 2, "--move",
                                                              "DX,DY (pixels)")
        for region in select_lights(pvg, args.kind, args.part, at, indices):
            if args.scale is not None:
                region.scale_laplacian(args.scale)
            if offset is not None:
                region.translate(*offset)
    _write(args, pvg)
    return 0


def retouch_command(args) -> int:
    from ..io.pvgfile import load
    pvg = load(args.input)
    fine = pvg.fields.get("fine")
    if fine is None:
        raise InputError(f"{args.input!r} has no fine-detail field to retouch")
    fine.coefficient = args.amount
    _write(args, pvg)
    return 0


def add_light_parsers(subparsers):
    """Register ``light`` and ``retouch`` on an argparse sub-parser set."""
    p = subparsers.add_parser(
        "light", help="list, scale, move or add highlights and shadows (middle level)",
        description="Edit the PVG's soft lights: scale (0 removes, 2 doubles) or move the ones "
                    "picked by --kind/--part/--at/--index (all by default), or paint a new one.")
    p.add_argument("input", help=".pvg file")
    p.add_argument("--list", action="store_true", help="print the lights and exit")
    _add_outputs(p, required=False)              # --list writes nothing
    p.add_argument("--kind", choices=("highlight", "shadow"), default=None,
                   help="pick lights of this kind (with --add: the new light's kind)")
    p.add_argument("--part", default=None,
                   help="pick lights on this facial part: skin, nose, ear, neck (with --add: its label)")
    p.add_argument("--at", default=None, metavar="X,Y", help="pick the lights reaching this pixel")
    p.add_argument("--index", default=None, metavar="I,J", help="pick lights by their --list number")
    p.add_argument("--scale", type=float, default=None, metavar="K",
                   help="multiply the picked lights by K (0 removes them, 2 doubles them)")
    p.add_argument("--move", default=None, metavar="DX,DY",
                   help="move the picked lights (pixels; a negative DX as --move=-10,4)")
    p.add_argument("--add", default=None, metavar="X,Y,RX,RY",
                   help="paint a new soft light: an ellipse of centre X,Y and semi-axes RX,RY")
    p.add_argument("--peak", type=float, default=None,
                   help="the new light's strength at its centre: a highlight adds this much "
                        f"brightness in colour units (default {DEFAULT_AMPLITUDE}), a shadow takes "
                        f"this share of the colour away (default {DEFAULT_SHADE})")
    p.add_argument("--feather", type=float, default=None,
                   help="the new light's falloff σ in pixels (default 20%% of its box's diagonal)")
    p.set_defaults(func=light_command)

    p = subparsers.add_parser("retouch", help="scale the fine details (0 removes them: skin retouch)")
    p.add_argument("input", help=".pvg file")
    p.add_argument("amount", type=float,
                   help="fine-detail coefficient: 0 removes them, 0.5 softens, 1 keeps (paper Table 1)")
    _add_outputs(p)
    p.set_defaults(func=retouch_command)
