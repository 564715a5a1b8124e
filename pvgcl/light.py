"""Soft lights: the default profile of a middle-level region.

A soft light is a polygon Ω (with holes), a falloff σ (``feather``, pixels)
and a peak change per channel (``amplitude``, colour units).  Its *light
image* is::

    g = amplitude · m̂,   m̂ = (G_σ * 1_Ω) / max(G_σ * 1_Ω)

the polygon's indicator blurred by a Gaussian truncated at
:data:`TRUNCATE` σ, normalised to a peak of 1.  ``g`` has compact support
(Ω grown by ``TRUNCATE·σ``), so its 5-point Laplacian ``Δ₅ g`` sums to zero
over the image, and rendering ``f += Δ₅ g`` with ``g`` added on the curve
pixels changes the render by exactly ``g`` (the Poisson problem is linear
and ``g`` solves its own Laplacian with its own boundary values).

Why this profile: light on skin is smooth at the scale of the highlight
(a specular lobe, a cast shadow's penumbra), so a blurred shape is what a
photo shows, and the same primitive is one SVG path with a
``feGaussianBlur`` of ``stdDeviation = σ``.  The paper's mesa (constant
Laplacian on Ω′, its negative on a ring of width δ) renders a plateau with
a steep rim instead: it stays available as ``profile="mesa"``.

Large σ are blurred on a grid coarser by an integer factor (σ stays at
least :data:`COARSE_SIGMA` coarse pixels, the polygon's coverage is area
averaged onto it) and interpolated back bilinearly; the coarse grid is
aligned to multiples of the factor in render coordinates, so a move by a
multiple of it moves ``g`` exactly.  The pattern is the Laplacian of the
``g`` actually used, so the render is exact whatever the grid.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from ._validate import JOB_BASE_BYTES, check_memory
from .render_grid import POLY_SHIFT, to_render_coords

#: The Gaussian is truncated at this many σ (its tail beyond is < 1.2 %).
TRUNCATE = 3.0
#: σ in coarse pixels at least, when blurring on a coarser grid.
COARSE_SIGMA = 3.0
#: The polygon's coverage of a coarse blur pixel is averaged over this many
#: fill pixels a side.
FILL_SUPERSAMPLING = 4
def soft_profile(polygon, holes, feather, scale: float = 1.0, shape=None):
    """The normalised profile ``m̂`` of a soft light on its window.

    Parameters
    ----------
    polygon : (N, 2) array, PVG pixel coordinates
    holes : sequence of (M, 2) arrays
    feather : float
        σ in PVG pixels (scaled with the render).
    scale : float
        Render scale.
    shape : (H, W), optional
        The render; the window is clipped to it.  None: the whole support.

    Returns
    -------
    (y0, x0, m) or None
        ``m`` (h, w) float32 in [0, 1] covers rows ``y0:y0+h``, columns
        ``x0:x0+w`` (None when the light covers no pixel of the render).
    """
    sigma = max(float(feather) * scale, 1e-3)
    factor = max(1, int(sigma // COARSE_SIGMA))
    if factor > FILL_SUPERSAMPLING:           # a multiple of the supersampling
        factor -= factor % FILL_SUPERSAMPLING
    reach = int(math.ceil(TRUNCATE * sigma)) + 2 * factor + 1
    outer = to_render_coords(polygon, scale)
    lo = np.floor(outer.min(axis=0)).astype(int) - reach
    hi = np.ceil(outer.max(axis=0)).astype(int) + reach + 1
    if shape is not None:                  # no pixel beyond `reach` can affect the render
        h, w = shape
        lo = np.maximum(lo, -reach)
        hi = np.minimum(hi, np.array([w, h]) + reach)
        if np.any(hi <= lo):
            return None
    lo = (lo // factor) * factor           # the coarse grid at multiples of the factor
    hi = lo + -(-(hi - lo) // factor) * factor
    size = hi - lo
    # the polygon is filled on a grid `fill` times coarser than the render and
    # area averaged `sub` times more onto the blur grid (a huge light never
    # fills a huge canvas; a small one is filled at full resolution)
    sub = min(factor, FILL_SUPERSAMPLING)
    fill = factor // sub
    canvas = np.zeros((size[1] // fill, size[0] // fill), dtype=np.uint8)

    def fixed(ring):
        at = (to_render_coords(ring, scale) - lo - (fill - 1) / 2) / fill
        return np.rint(at * (1 << POLY_SHIFT)).astype(np.int32)

    cv2.fillPoly(canvas, [fixed(polygon)], 255, lineType=cv2.LINE_8, shift=POLY_SHIFT)
    for hole in holes:
        cv2.fillPoly(canvas, [fixed(hole)], 0, lineType=cv2.LINE_8, shift=POLY_SHIFT)
    m = canvas.astype(np.float32) * np.float32(1 / 255)
    if sub > 1:
        m = cv2.resize(m, (size[0] // factor, size[1] // factor), interpolation=cv2.INTER_AREA)
    radius = int(math.ceil(TRUNCATE * sigma / factor))
    m = cv2.GaussianBlur(m, (2 * radius + 1, 2 * radius + 1), sigma / factor,
                         borderType=cv2.BORDER_CONSTANT)
    peak = float(m.max())
    if peak <= 0:
        return None
    m *= np.float32(1.0 / peak)
    return _visible_part(m, lo, size, factor, shape, sigma)


def _visible_part(m, lo, size, factor, shape, sigma):
    """``(y0, x0, m)`` of the part of a profile ``m`` (on a grid ``factor``
    times coarser than the render, its corner at render pixel ``lo``, ``size``
    render pixels) inside the render ``shape`` (None: all of it), upsampled
    to render pixels; None when nothing of it is left.  ``sigma`` (render
    pixels) names the light in a memory error."""
    if shape is not None:
        h, w = shape
    # the part of the canvas the caller sees, in canvas pixels
    fx0, fy0 = (max(0, -lo[0]), max(0, -lo[1])) if shape is not None else (0, 0)
    fx1, fy1 = (min(size[0], w - lo[0]), min(size[1], h - lo[1])) if shape is not None \
        else (size[0], size[1])
    if fx1 <= fx0 or fy1 <= fy0:
        return None
    if factor > 1:
        # bilinear upsampling of the coarse pixels that part needs (one more
        # each side, so the block's own border never shows)
        cx0, cy0 = max(0, fx0 // factor - 1), max(0, fy0 // factor - 1)
        cx1 = min(m.shape[1], -(-fx1 // factor) + 1)
        cy1 = min(m.shape[0], -(-fy1 // factor) + 1)
        # the upsampled block spans whole coarse pixels: bounded before allocating
        check_memory(JOB_BASE_BYTES + 4 * (cx1 - cx0) * (cy1 - cy0) * factor ** 2,
                     f"a soft light of feather {sigma:g} px at factor {factor}")
        block = cv2.resize(m[cy0:cy1, cx0:cx1], ((cx1 - cx0) * factor, (cy1 - cy0) * factor),
                           interpolation=cv2.INTER_LINEAR)
        m = block[fy0 - cy0 * factor:fy1 - cy0 * factor, fx0 - cx0 * factor:fx1 - cx0 * factor]
    else:
        m = m[fy0:fy1, fx0:fx1]
    if not m.any():
        return None
    x0, y0 = int(lo[0] + fx0), int(lo[1] + fy0)
    return y0, x0, np.ascontiguousarray(m)


#: Pixels at most in the canvas of a light's profile computed for a query
#: (κ, ``regions_at``) rather than a render: larger lights are sampled coarser.
QUERY_PIXELS = 1 << 22


def query_profile(polygon, holes, feather):
    """:func:`soft_profile` for questions about a light (its κ, its value at
    a point) rather than a render: the whole light, on a grid coarse enough
    to hold at most :data:`QUERY_PIXELS` pixels.

    Returns
    -------
    (y0, x0, m, scale) or None
        ``m`` covers rows ``y0:``, columns ``x0:`` of the grid at ``scale``.
    """
    span = np.ptp(np.asarray(polygon, dtype=np.float64), axis=0) + 2 * TRUNCATE * float(feather) + 8
    area = float(span[0]) * float(span[1])
    scale = min(1.0, math.sqrt(QUERY_PIXELS / max(area, 1.0)))
    prof = soft_profile(polygon, holes, feather, scale)
    return None if prof is None else (*prof, scale)


def laplacian5(g: np.ndarray) -> np.ndarray:
    """The renderer's 5-point Laplacian with its Neumann image border
    (an outside neighbour is dropped): replicate padding, per channel."""
    return cv2.Laplacian(g, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)


def soft_kappa(polygon, holes, feather) -> float:
    """``κ = Σ max(−Δ₅ m̂, 0)`` of a soft light at scale 1, so that its paper
    integral Laplacian is ``P = amplitude · κ`` (the sum over the pixels
    where the paper's Laplacian ``−Δ₅ g`` is positive, as P is over Ω′ for a
    mesa; a light too large for :data:`QUERY_PIXELS` is measured coarser,
    which κ, a sum of second differences, hardly depends on)."""
    prof = query_profile(polygon, holes, feather)
    if prof is None:
        return 1.0
    lap = laplacian5(prof[2])
    kappa = float(np.maximum(-lap, 0.0).sum(dtype=np.float64))
    return kappa if kappa > 0 else 1.0
