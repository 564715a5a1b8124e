"""Rasterization: from primitives to the discrete Poisson system.

:func:`rasterize` turns a :class:`~pvgcl.model.HierarchicalPVG` into the system
the renderer solves, per channel::

    u[y,x-1] + u[y,x+1] + u[y-1,x] + u[y+1,x] - deg·u[y,x] = f[y,x]   off the mask
    u[y,x] = values[y,x]                                             on the mask

with a Neumann image border (an outside neighbour is dropped and ``deg``
counts the inside neighbours only).

How the levels compose into ``f`` (the "laplacian" of the system)
-----------------------------------------------------------------
1. **top**: ``f = Σ coefficient·field`` over the enabled fields whose kind is
   rendered (``"fpr"`` → ``"fine"``, ``"rpr"`` → ``"residual"``).
2. **compensation**: when the residual field is rendered together with middle
   regions, each rendered region's *extracted* state (``region.origin``) is
   subtracted, scaled by the residual's coefficient: the residual field of a
   vectorized portrait already holds its highlights and shadows, so an
   unedited PVG renders the photo with or without the middle level, and only
   edits of the regions (strength, opacity, shape, removal) change it.
3. **middle**: regions are applied in list order (first is lowest), each on
   its support Ω with its pattern ``p`` (``−P/|Ω′|`` on Ω′, ``+P/|Ω∖Ω′|`` on
   the ring) and opacity α:

   - ``"dodge"`` (paper Eq. 4) and ``"burn"`` (Eq. 5): ``f ← f + α·p``.  The
     two are the same operation in the Laplacian domain (``Δ1 = 0``); the mode
     records the intent (dodge brightens with ``P > 0``, burn darkens with
     ``P < 0``).
   - ``"alpha"`` (Eq. 3): ``f ← (1 − α)·f + α·p`` on Ω; outside Ω unchanged.

The base level gives the mask and its values; ``f`` is zero on the mask.
The rendered top-level fields also add ``Σ coefficient·field.boundary`` to the
values on the mask (see :class:`~pvgcl.model.Field`): with both fields an
unedited vectorized portrait renders the photo on the curve pixels too.

Curves are rasterized per side: each side is the polyline offset by
:data:`SIDE_OFFSET` pixels along its (mitred) normal, sampled every
:data:`SAMPLE_STEP` pixels and rounded to pixel centres, which yields an
8-connected chain per side.  An 8-connected chain cannot be crossed by the
4-neighbour couplings of the 5-point stencil, so one side's colour cannot leak
to the other.  Pixels claimed several times take the mean of the claims.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import InputError
from .model import MAX_PIXELS, MAX_SIDE, default_delta

#: Primitive kinds, and which level each belongs to.
PRIMITIVE_KINDS = ("dc", "hpr", "spr", "fpr", "rpr")
LEVEL_KINDS = {"base": ("dc",), "middle": ("hpr", "spr"), "top": ("fpr", "rpr")}
REGION_KIND_OF = {"highlight": "hpr", "shadow": "spr"}
FIELD_KIND_OF = {"fine": "fpr", "residual": "rpr"}
#: Distance in pixels of each side's chain from the curve.  It exceeds √2/2,
#: so the two sides' samples never round to the same pixel.
SIDE_OFFSET = 0.75
#: Spacing of the samples along a side; ≤ 0.5 px keeps the chain 8-connected.
SAMPLE_STEP = 0.5
#: Longest miter at a sharp corner, in units of SIDE_OFFSET.
MAX_MITER = 2.0
#: cv2.fillPoly fractional bits for sub-pixel polygon vertices.
_POLY_SHIFT = 4


@dataclass
class DiscreteSystem:
    """The discrete Poisson problem of a PVG.

    Attributes
    ----------
    mask : (H, W) bool
        Dirichlet (diffusion-curve) pixels.
    values : (H, W, 3) float32
        Colours on the mask (zero elsewhere).
    laplacian : (H, W, 3) float32
        The right-hand side ``f`` (zero on the mask).
    """

    mask: np.ndarray
    values: np.ndarray
    laplacian: np.ndarray

    @property
    def shape(self):
        return self.mask.shape

    @property
    def dirichlet_ratio(self) -> float:
        """Fraction of pixels on the mask."""
        return float(self.mask.mean())


def parse_levels(levels=None) -> frozenset:
    """The primitive kinds a ``levels`` specification selects.

    Parameters
    ----------
    levels : None, str or iterable of str
        ``None`` or ``"all"`` selects everything.  Otherwise names among the
        levels ``"base"``, ``"middle"``, ``"top"`` and the primitive kinds
        ``"dc"``, ``"hpr"``, ``"spr"``, ``"fpr"``, ``"rpr"``, given as an
        iterable or one string separated by ``+``, ``,`` or spaces
        (``"base+top"``, ``"dc,hpr"``).

    Returns
    -------
    frozenset of str
        Primitive kinds; ``"dc"`` is always included.
    """
    if levels is None:
        return frozenset(PRIMITIVE_KINDS)
    if isinstance(levels, str):
        names = levels.replace("+", " ").replace(",", " ").split()
    else:
        try:
            names = [str(n) for n in levels]
        except TypeError:
            raise InputError(f"levels must be a string or a list of names, got {levels!r}") from None
    kinds = {"dc"}
    for name in names:
        key = name.strip().lower()
        if key == "all":
            kinds.update(PRIMITIVE_KINDS)
        elif key in LEVEL_KINDS:
            kinds.update(LEVEL_KINDS[key])
        elif key in PRIMITIVE_KINDS:
            kinds.add(key)
        else:
            raise InputError(f"unknown level {name!r}: use base, middle, top, all "
                             "or the kinds dc, hpr, spr, fpr, rpr")
    return frozenset(kinds)


def scaled_shape(pvg, scale: float):
    """``(height, width)`` of a render at ``scale``."""
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise InputError(f"scale must be a positive number, got {scale!r}") from None
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"scale must be a positive number, got {scale}")
    h, w = max(1, round(pvg.height * scale)), max(1, round(pvg.width * scale))
    if h > MAX_SIDE or w > MAX_SIDE or h * w > MAX_PIXELS:
        raise InputError(f"a render at scale {scale:g} would be {w}×{h}, over the size limit")
    return h, w


def to_render_coords(points, scale: float) -> np.ndarray:
    """Map PVG pixel coordinates to those of a render at ``scale``."""
    return (np.asarray(points, dtype=np.float64) + 0.5) * scale - 0.5


# --------------------------------------------------------------------- base
def _side_normals(pts: np.ndarray, closed: bool) -> np.ndarray:
    """Mitred left normals ``(dy, −dx)`` at each vertex, length ≤ MAX_MITER."""
    seg = np.diff(pts, axis=0)
    seg /= np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)[:, None]
    seg_n = np.stack([seg[:, 1], -seg[:, 0]], axis=1)
    before = np.vstack([seg_n[-1:] if closed else seg_n[:1], seg_n])
    after = np.vstack([seg_n, seg_n[:1] if closed else seg_n[-1:]])
    return _mitre(before, after)


def _mitre(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Mitred normal at a vertex from the unit normals of the segments before and after it."""
    bisector = before + after
    length = np.hypot(bisector[:, 0], bisector[:, 1])
    # Opposite segments (a 180° turn) have no bisector: fall back to one side.
    flat = length < 1e-9
    bisector[flat] = before[flat]
    length[flat] = 1.0
    bisector /= length[:, None]
    cos_half = np.abs(np.sum(bisector * after, axis=1))
    return bisector / np.maximum(cos_half, 1.0 / MAX_MITER)[:, None]


def _all_side_samples(curves, scale: float):
    """Both sides' samples of all curves at once, concatenated in the
    same order (curve by curve, left side then right), with the same values:
    every step is elementwise or a per-curve gather, so batching changes no
    bit.  None when no curve has two distinct vertices."""
    curves = list(curves)
    if not curves:
        return None
    counts = np.fromiter((len(c.points) for c in curves), np.int64, len(curves))
    pts = to_render_coords(np.vstack([c.points for c in curves]), scale)
    left = np.vstack([c.left for c in curves])
    right = np.vstack([c.right for c in curves])
    cid = np.repeat(np.arange(len(curves)), counts)
    first = np.zeros(len(pts), bool)
    first[np.cumsum(counts) - counts] = True
    # drop repeated consecutive vertices (the first of each curve stays)
    keep = first.copy()
    keep[1:] |= np.any(np.diff(pts, axis=0) != 0, axis=1)
    pts, left, right, cid = pts[keep], left[keep], right[keep], cid[keep]
    n = np.bincount(cid, minlength=len(curves))
    good = n >= 2
    sel = good[cid]
    pts, left, right, cid = pts[sel], left[sel], right[sel], cid[sel]
    n = n[good]
    if len(n) == 0:
        return None
    cid = np.repeat(np.arange(len(n)), n)          # renumbered: curves with ≥ 2 vertices
    end = np.cumsum(n)
    start = end - n
    a, b = pts[start], pts[end - 1]
    near = np.all(np.abs(a - b) <= 1e-8 + 1e-5 * np.abs(b), axis=1)   # np.allclose
    model_closed = np.array([c.closed for c, g in zip(curves, good) if g], bool)
    closed = model_closed & (n > 2) & near
    # a closed curve's last vertex (and colours) become copies of its first
    last = end[closed] - 1
    pts[last], left[last], right[last] = pts[start[closed]], left[start[closed]], right[start[closed]]
    # mitred normals per vertex (as _side_normals): closed curves use their
    # vertices without the repeated last one and repeat normal 0 there
    idx = np.arange(len(pts))
    local = idx - start[cid]
    m = n - closed                                 # vertices entering the normals
    is_last = local == m[cid] - 1                  # last vertex entering the normals
    seg = pts[np.minimum(idx + 1, len(pts) - 1)] - pts
    seg /= np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)[:, None]
    seg_n = np.stack([seg[:, 1], -seg[:, 0]], axis=1)  # valid where local < m − 1
    c_closed = closed[cid]
    first_seg = start[cid]
    last_seg = start[cid] + m[cid] - 2
    before = seg_n[np.where(local >= 1, idx - 1, np.where(c_closed, last_seg, first_seg))]
    after = seg_n[np.where(is_last | (local >= m[cid]), np.where(c_closed, first_seg, last_seg),
                           idx)]
    normals = _mitre(before, after)
    normals[last] = normals[start[closed]]
    # both sides of every curve as polylines, interleaved curve by curve
    side_pts = np.stack([pts + SIDE_OFFSET * normals, pts + -1.0 * SIDE_OFFSET * normals])
    side_rgb = np.stack([left, right])
    poly_start = np.repeat(start, 2)              # per polyline (curve j: 2j left, 2j+1 right)
    poly_n = np.repeat(n, 2)
    poly_side = np.tile([0, 1], len(n))
    order = (poly_side.repeat(poly_n) * len(pts)
             + np.repeat(poly_start, poly_n) + _ranges(poly_n))
    vp = side_pts.reshape(-1, 2)[order]
    vc = side_rgb.reshape(-1, 3)[order]
    return _sample_polylines(vp, vc, poly_n)


def _ranges(lengths: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(k)`` for each ``k`` of ``lengths``."""
    total = int(lengths.sum())
    return np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)


def _sample_polylines(pts: np.ndarray, colors: np.ndarray, lengths: np.ndarray):
    """Samples every ≤ SAMPLE_STEP px along consecutive polylines (``lengths`` vertices
    each) concatenated.  Each polyline's last vertex is a segment of length 0
    to itself: one sample at t = 0, which is the vertex exactly."""
    nxt = np.arange(1, len(pts) + 1)
    nxt[np.cumsum(lengths) - 1] -= 1
    a, b = pts, pts[nxt]
    seg_len = np.hypot(*(b - a).T)
    n = np.maximum(np.ceil(seg_len / SAMPLE_STEP).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(a)), n)
    start = np.cumsum(n) - n
    t = (np.arange(n.sum()) - np.repeat(start, n)) / np.repeat(n, n)
    t = t[:, None]
    xy = a[seg] * (1 - t) + b[seg] * t
    rgb = colors[seg] * (1 - t) + colors[nxt][seg] * t
    return xy, rgb


def rasterize_base(pvg, scale: float = 1.0):
    """Dirichlet mask and values of the diffusion curves.

    Returns
    -------
    mask : (H, W) bool
    values : (H, W, 3) float32
    """
    h, w = scaled_shape(pvg, scale)
    samples = _all_side_samples(pvg.curves, scale)
    values = np.zeros((h, w, 3), dtype=np.float32)
    if samples is None:
        return np.zeros((h, w), dtype=bool), values
    xy, rgb = samples
    col = np.rint(xy[:, 0]).astype(np.int64)
    row = np.rint(xy[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    index = row[inside] * w + col[inside]
    rgb = rgb[inside]
    # A pixel hit by several samples of the same side just repeats that
    # side's colour; the mean also resolves (rare) claims by different sides.
    # Sums over the hit pixels only (numbered by np.unique; bincount adds
    # each pixel's samples in input order, as over the whole grid).
    pixels, slot = np.unique(index, return_inverse=True)
    count = np.bincount(slot, minlength=len(pixels))
    mask = np.zeros(h * w, dtype=bool)
    mask[pixels] = True
    mean = np.empty((len(pixels), 3))
    for ch in range(3):
        mean[:, ch] = np.bincount(slot, weights=rgb[:, ch], minlength=len(pixels)) / count
    values.reshape(h * w, 3)[pixels] = mean
    return mask.reshape(h, w), values


# ------------------------------------------------------------------- middle
@dataclass
class RegionPattern:
    """A region's Laplacian pattern on its bounding box (render coordinates).

    ``support`` is Ω, ``pattern`` is ``−P/|Ω′|`` on Ω′ and ``+P/|Ω∖Ω′|`` on the
    ring, zero outside Ω; both cover rows ``y0:y0+h`` and columns ``x0:x0+w``.
    """

    y0: int
    x0: int
    support: np.ndarray
    pattern: np.ndarray

    @property
    def window(self):
        h, w = self.support.shape
        return slice(self.y0, self.y0 + h), slice(self.x0, self.x0 + w)


def region_pattern(polygon, holes, laplacian, delta, shape, scale: float = 1.0):
    """Rasterize one region's Laplacian pattern (see :class:`RegionPattern`).

    Parameters
    ----------
    polygon : (N, 2) array, PVG pixel coordinates
    holes : sequence of (M, 2) arrays
    laplacian : (3,) array
        Integral Laplacian P; it is invariant under scaling (a sum over pixels
        of ``f`` approximates ``∫Δu dA``, which has no length unit).
    delta : float
        Shrink distance in PVG pixels (scaled with the render).
    shape : (H, W) of the render
    Returns ``None`` when the region covers no pixel of the render.
    """
    h, w = shape
    outer = to_render_coords(polygon, scale)
    lo = np.floor(outer.min(axis=0)).astype(int) - 1
    hi = np.ceil(outer.max(axis=0)).astype(int) + 2
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], w), min(hi[1], h)
    if x1 <= x0 or y1 <= y0:
        return None
    # One pixel of padding beyond the window so the distance transform sees
    # the outside of regions cut by the image border as outside.
    canvas = np.zeros((y1 - y0 + 2, x1 - x0 + 2), dtype=np.uint8)
    origin = np.array([x0 - 1, y0 - 1], dtype=np.float64)

    def fixed(poly):
        return np.rint((poly - origin) * (1 << _POLY_SHIFT)).astype(np.int32)

    cv2.fillPoly(canvas, [fixed(outer)], 1, lineType=cv2.LINE_8, shift=_POLY_SHIFT)
    for hole in holes:
        cv2.fillPoly(canvas, [fixed(to_render_coords(hole, scale))], 0,
                     lineType=cv2.LINE_8, shift=_POLY_SHIFT)
    support = canvas[1:-1, 1:-1].astype(bool)
    if not support.any():
        return None
    # Distance of each pixel of Ω to the nearest pixel outside Ω (border
    # pixels of Ω are at distance 1).  Regions touching the image border are
    # not shrunk from the border itself, so pad the window with Ω there.
    dist_canvas = canvas.copy()
    if x0 == 0:
        dist_canvas[:, 0] = dist_canvas[:, 1]
    if y0 == 0:
        dist_canvas[0, :] = dist_canvas[1, :]
    if x1 == w:
        dist_canvas[:, -1] = dist_canvas[:, -2]
    if y1 == h:
        dist_canvas[-1, :] = dist_canvas[-2, :]
    dist = cv2.distanceTransform(dist_canvas, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    inner = support & (dist > delta * scale)
    if not inner.any():
        inner = support & (dist >= dist[support].max())
    ring = support & ~inner
    p = np.asarray(laplacian, dtype=np.float64)
    pattern = np.zeros(support.shape + (3,), dtype=np.float32)
    if ring.any():
        pattern[inner] = (-p / inner.sum()).astype(np.float32)
        pattern[ring] = (p / ring.sum()).astype(np.float32)
    return RegionPattern(int(y0), int(x0), support, pattern)


def _pattern_of(region, shape, scale, origin=False, cache=None, used=None):
    """The region's (or its origin's) :class:`RegionPattern`; with ``cache`` (a
    dict) looked up by a snapshot of everything the pattern depends on
    (geometry, P, δ, render shape and scale — not opacity or blend), the key
    added to the set ``used``."""
    if origin:
        o = region.origin
        delta = o["delta"] if o["delta"] is not None else default_delta(o["polygon"])
        args = (o["polygon"], o["holes"], o["laplacian"], delta)
    else:
        args = (region.polygon, region.holes, region.laplacian, region.delta)
    if cache is None:
        return region_pattern(*args, shape, scale)
    polygon, holes, laplacian, delta = args
    key = (_array_key(polygon), tuple(_array_key(h) for h in holes), _array_key(laplacian),
           float(delta), tuple(shape), float(scale))
    pat = cache.get(key, False)
    if pat is False:
        pat = cache[key] = region_pattern(*args, shape, scale)
        if pat is not None:   # shared between calls: read-only
            pat.support.flags.writeable = pat.pattern.flags.writeable = False
    used.add(key)
    return pat


def _array_key(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.shape, a.tobytes()


def apply_middle(f: np.ndarray, pvg, kinds, scale: float = 1.0, cache=None) -> np.ndarray:
    """Apply the rendered middle-level regions onto a top-level Laplacian.

    ``f`` (H×W×3 float32) is modified in place and returned; see the module
    docstring for the composition rules.  ``cache``: optional dict of region
    patterns kept between calls (the :class:`~pvgcl.renderer.Renderer` keeps
    one per system); after the call it holds only the patterns this call used.
    The result does not depend on it.
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    used = set()
    try:
        return _apply_middle(f, pvg, kinds, scale, cache, used)
    finally:
        if cache is not None:
            for key in [k for k in cache if k not in used]:
                del cache[key]


def _apply_middle(f, pvg, kinds, scale, cache, used):
    regions = [r for r in pvg.regions if REGION_KIND_OF[r.kind] in kinds]
    if not regions:
        return f
    shape = f.shape[:2]
    weight = _compensation_weight(pvg, kinds)
    if weight:
        for region in regions:
            if region.origin is None:
                continue
            pat = _pattern_of(region, shape, scale, origin=True, cache=cache, used=used)
            if pat is not None:
                f[pat.window] -= (weight * region.origin["opacity"]) * pat.pattern
    for region in regions:
        pat = _pattern_of(region, shape, scale, cache=cache, used=used)
        if pat is None:
            continue
        a = region.opacity
        window = f[pat.window]
        if region.blend == "alpha":
            s = pat.support
            window[s] = (1.0 - a) * window[s] + a * pat.pattern[s]
        else:
            window += a * pat.pattern
    return f


def _compensation_weight(pvg, kinds) -> float:
    residual = pvg.fields.get("residual")
    if "rpr" not in kinds or residual is None or not residual.enabled:
        return 0.0
    return residual.coefficient


# ---------------------------------------------------------------------- top
def top_laplacian(pvg, kinds, scale: float = 1.0) -> np.ndarray:
    """The top-level part of ``f``: ``Σ coefficient·field`` of the rendered fields.

    At ``scale ≠ 1`` each field is resampled bilinearly and divided by
    ``scale²``: the 5-point Laplacian of a function sampled ``s`` times more
    densely is ``1/s²`` as large per pixel.

    Returns
    -------
    (H, W, 3) float32
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    f = np.zeros((h, w, 3), dtype=np.float32)
    for field in _rendered_fields(pvg, kinds):
        lap = field.laplacian
        if (h, w) != lap.shape[:2]:
            lap = cv2.resize(lap, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(
                (pvg.width / w) * (pvg.height / h))
        f += np.float32(field.coefficient) * lap
    return f


def _rendered_fields(pvg, kinds):
    for name, field in pvg.fields.items():
        if FIELD_KIND_OF[name] in kinds and field.enabled and field.coefficient != 0:
            yield field


def top_boundary(pvg, kinds, scale: float = 1.0):
    """The top level's colour offsets on curve pixels, ``Σ coefficient·boundary``.

    Resampled bilinearly at ``scale ≠ 1`` (they are colours, not
    Laplacians).  Returns ``None`` when no rendered field has a boundary.

    Returns
    -------
    (H, W, 3) float32 or None
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    total = None
    for field in _rendered_fields(pvg, kinds):
        if field.boundary is None:
            continue
        b = field.boundary
        if (h, w) != b.shape[:2]:
            b = cv2.resize(b, (w, h), interpolation=cv2.INTER_LINEAR)
        term = np.float32(field.coefficient) * b
        total = term if total is None else total + term
    return total


def rasterize(pvg, levels=None, scale: float = 1.0) -> DiscreteSystem:
    """The discrete Poisson system of ``pvg`` for the chosen levels.

    Parameters
    ----------
    pvg : HierarchicalPVG
    levels : see :func:`parse_levels`; default all levels.
    scale : float
        Render size relative to the PVG grid (2.0 doubles width and height).

    Returns
    -------
    DiscreteSystem
        ``mask`` (H×W bool), ``values`` and ``laplacian`` (H×W×3 float32) of
        the render grid ``(round(height·scale), round(width·scale))``.
    """
    kinds = parse_levels(levels)
    mask, values = rasterize_base(pvg, scale)
    offsets = top_boundary(pvg, kinds, scale)
    if offsets is not None:
        values[mask] += offsets[mask]
    f = apply_middle(top_laplacian(pvg, kinds, scale), pvg, kinds, scale)
    f[mask] = 0.0
    return DiscreteSystem(mask, values, f)
