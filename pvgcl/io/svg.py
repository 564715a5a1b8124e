"""SVG export of the editable levels, for viewing in a browser.

The SVG shows the base curves and the middle regions; the top-level fields are
pixel data and are not drawn (pass ``background=`` a render to underlay it).

- Each diffusion curve is drawn twice, as polylines offset to its left and
  right by half a stroke, in its side colours (one ``<polyline>`` per run of
  nearly constant colour), inside ``<g class="curve" data-label=…>``.
- Each region is a ``<path>`` with ``fill-rule="evenodd"`` (outer ring and
  holes) and its parameters in ``data-*`` attributes (``data-profile``,
  ``data-blend``, ``data-opacity``, ``data-label``).  A soft light is the
  path blurred by an ``feGaussianBlur`` of ``stdDeviation`` its feather, in
  its colour at opacity its peak amplitude, screened (highlights) or
  multiplied (shadows) onto what lies beneath (``data-amplitude``,
  ``data-feather``).  A mesa is a white (highlight) or black (shadow) fill
  with fill opacity proportional to its opacity and a dashed outline
  (``data-laplacian``, ``data-delta``).
- Coordinates are the PVG's pixel coordinates: the ``viewBox`` is
  ``-0.5 -0.5 width height`` so pixel centres sit at integers.
"""
from __future__ import annotations

import base64
from xml.sax.saxutils import quoteattr

import cv2
import numpy as np

from .._validate import as_rgb
from ..errors import InputError
from ..model import HierarchicalPVG
from ..rasterize import side_normals
from .atomic import atomic_write

#: Colour change (max over channels, in [0,1]) that starts a new polyline run.
COLOR_RUN_TOLERANCE = 1.0 / 64.0
STROKE_WIDTH = 1.0
REGION_STYLE = {"highlight": ("#ffffff", "#ffb000"), "shadow": ("#000000", "#2060ff")}


def _hex(rgb) -> str:
    r, g, b = (int(round(255 * float(np.clip(v, 0, 1)))) for v in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def _fmt(points) -> str:
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in points)


def _runs(colors: np.ndarray):
    """Index ranges [start, end] (inclusive) of nearly constant colour."""
    start = 0
    for i in range(1, len(colors)):
        if np.max(np.abs(colors[i] - colors[start])) > COLOR_RUN_TOLERANCE or i == len(colors) - 1:
            yield start, i
            start = i


def _curve_svg(curve) -> str:
    pts = curve.points
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
    pts, left, right = pts[keep], curve.left[keep], curve.right[keep]
    if len(pts) < 2:
        return ""
    normals = side_normals(pts, closed=False)
    parts = []
    for sign, colors in ((0.5, left), (-0.5, right)):
        side = pts + sign * STROKE_WIDTH * normals
        for a, b in _runs(colors):
            color = _hex(colors[a:b + 1].mean(axis=0))
            parts.append(f'<polyline points="{_fmt(side[a:b + 1])}" stroke="{color}"/>')
    left_label, right_label = (quoteattr(v or "") for v in curve.side_labels)
    return (f'<g class="curve" data-label={quoteattr(curve.label or "")} '
            f'data-left-label={left_label} data-right-label={right_label} '
            f'data-in-mask="{str(curve.in_mask).lower()}">' + "".join(parts) + "</g>")


def _region_svg(region, index: int) -> str:
    rings = [region.polygon, *region.holes]
    d = " ".join("M " + " L ".join(f"{x:.2f} {y:.2f}" for x, y in ring) + " Z" for ring in rings)
    common = (f'class="region {region.kind}" d="{d}" fill-rule="evenodd" '
              f'data-profile="{region.profile}" data-blend="{region.blend}" '
              f'data-opacity="{region.opacity:g}" data-label={quoteattr(region.label or "")}')
    if region.profile == "mesa":
        fill, stroke = REGION_STYLE[region.kind]
        p = ",".join(f"{v:.6g}" for v in region.laplacian)
        return (f'<path {common} fill="{fill}" fill-opacity="{0.35 * region.opacity:.3f}" '
                f'stroke="{stroke}" stroke-dasharray="3 2" data-laplacian="{p}" '
                f'data-delta="{region.delta:.6g}"/>')
    # A soft light is its polygon blurred by σ = feather: an SVG Gaussian blur.
    # Highlights add light (screen is the nearest SVG blend), shadows darken
    # in proportion to what lies beneath (multiply by black at opacity s).
    amp = region.amplitude
    a = ",".join(f"{v:.6g}" for v in amp)
    peak = float(np.abs(amp).max())
    if region.kind == "highlight":
        fill, blend = _hex(np.clip(amp, 0, None) / max(peak, 1e-9)), "screen"
    else:
        fill, blend = "#000000", "multiply"
    return (f'<filter id="light{index}" x="-100%" y="-100%" width="300%" height="300%">'
            f'<feGaussianBlur stdDeviation="{region.feather:.4g}"/></filter>'
            f'<path {common} fill="{fill}" fill-opacity="{min(1.0, peak) * region.opacity:.4f}" '
            f'filter="url(#light{index})" style="mix-blend-mode:{blend}" '
            f'data-amplitude="{a}" data-feather="{region.feather:.6g}"/>')


def to_svg(pvg: HierarchicalPVG, background=None) -> str:
    """The SVG document as text; see the module docstring.

    Parameters
    ----------
    pvg : HierarchicalPVG
    background : (H, W, 3) float array in [0, 1], optional
        An image (e.g. a render) embedded as a PNG underlay.
    """
    if not isinstance(pvg, HierarchicalPVG):
        raise InputError(f"export_svg() needs a HierarchicalPVG, got {type(pvg).__name__}")
    w, h = pvg.width, pvg.height
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'viewBox="-0.5 -0.5 {w} {h}">',
           f"<title>pvgcl PVG {w}×{h}: {len(pvg.curves)} curves, {len(pvg.regions)} regions</title>"]
    if background is not None:
        bg = as_rgb(background, "background")
        if bg.shape != (h, w, 3):
            raise InputError(f"background must be {h}×{w}×3 like the PVG, got {bg.shape}")
        png = cv2.imencode(".png", cv2.cvtColor(np.rint(np.clip(bg, 0, 1) * 255).astype(np.uint8),
                                                cv2.COLOR_RGB2BGR))[1]
        out.append(f'<image x="-0.5" y="-0.5" width="{w}" height="{h}" '
                   f'href="data:image/png;base64,{base64.b64encode(png.tobytes()).decode()}"/>')
    else:
        out.append(f'<rect x="-0.5" y="-0.5" width="{w}" height="{h}" fill="#808080"/>')
    out.append(f'<g class="base" fill="none" stroke-width="{STROKE_WIDTH}" '
               'stroke-linejoin="round" stroke-linecap="round">')
    out.extend(_curve_svg(c) for c in pvg.curves)
    out.append("</g>")
    out.append('<g class="middle" stroke-width="0.8">')
    out.extend(_region_svg(r, i) for i, r in enumerate(pvg.regions))
    out.append("</g></svg>\n")
    return "\n".join(out)


def export_svg(pvg: HierarchicalPVG, path, background=None) -> None:
    """Write the SVG of ``pvg`` to ``path`` atomically; see :func:`to_svg`."""
    text = to_svg(pvg, background).encode("utf-8")
    atomic_write(path, lambda handle: handle.write(text))
