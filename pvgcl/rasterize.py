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

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import InputError
from ._validate import (JOB_BASE_BYTES, MAX_COORDINATE, MAX_PIXELS, MAX_SIDE,
                        RASTERIZE_BYTES_PER_PIXEL, as_number, check_job_memory, check_memory)
from .model import HierarchicalPVG, default_delta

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
#: Curves are sampled only within this many pixels of the render: off the
#: render a sample claims nothing, and the margin keeps each chain
#: 8-connected up to the border.
CLIP_MARGIN = 2.0
#: Sampling work allowed per pixel of the render (an ordinary portrait's
#: curves need well under 1), plus a floor for small renders.
MAX_SAMPLES_PER_PIXEL = 4
#: Peak memory per sample of the base rasterization (measured ~85 B).
BYTES_PER_SAMPLE = 100
SAMPLE_BUDGET_FLOOR = 1 << 20
#: Longest miter at a sharp corner, in units of SIDE_OFFSET.
MAX_MITER = 2.0
#: cv2.fillPoly fractional bits for sub-pixel polygon vertices.
_POLY_SHIFT = 4
#: Largest render coordinate a polygon vertex may have (int32 fixed point).
MAX_RENDER_COORDINATE = float(2 ** (31 - _POLY_SHIFT - 1))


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
    scale = as_number(scale, "scale", 0.0, low_open=True)
    if max(pvg.height, pvg.width) * scale > MAX_SIDE + 1:     # before rounding overflows
        raise InputError(f"a render at scale {scale:g} would be over {MAX_SIDE} px a side, "
                         "the size limit")
    h, w = max(1, round(pvg.height * scale)), max(1, round(pvg.width * scale))
    if h > MAX_SIDE or w > MAX_SIDE or h * w > MAX_PIXELS:
        raise InputError(f"a render at scale {scale:g} would be {w}×{h}, over the size limit")
    if scale * MAX_COORDINATE > MAX_RENDER_COORDINATE:
        # only small PVGs render this large; their regions' vertices must still
        # fit the fixed-point polygon fill at this scale
        outlines = [a for r in pvg.regions for a in (r.polygon, *r.holes, *(
            () if r.origin is None else (r.origin["polygon"], *r.origin["holes"])))]
        reach = max((float(np.abs(a).max()) for a in outlines), default=0.0)
        if (reach + 1.0) * scale > MAX_RENDER_COORDINATE:
            raise InputError(f"at scale {scale:g} the regions' vertices (up to {reach:g} px) "
                             "leave the coordinate range of a render")
    return h, w


def to_render_coords(points, scale: float) -> np.ndarray:
    """Map PVG pixel coordinates to those of a render at ``scale``."""
    return (np.asarray(points, dtype=np.float64) + 0.5) * scale - 0.5


# --------------------------------------------------------------------- base
def side_normals(pts: np.ndarray, closed: bool) -> np.ndarray:
    """Mitred left normals ``(dy, −dx)`` at each vertex, length ≤ MAX_MITER."""
    seg = np.diff(pts, axis=0)
    seg /= np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)[:, None]
    seg_n = np.stack([seg[:, 1], -seg[:, 0]], axis=1)
    before = np.vstack([seg_n[-1:] if closed else seg_n[:1], seg_n])
    after = np.vstack([seg_n, seg_n[:1] if closed else seg_n[-1:]])
    return _mitre(before, after)


def _mitre(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Mitred normal at a vertex from the unit normals of the segments before and after it."""
    return _mitre_planar(before.T, after.T).T


def _mitre_planar(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """:func:`_mitre` of (2, N) normals ``(x row, y row)``, returning (2, N).

    Planar, as the rest of the base rasterization: numpy's inner loops then run
    along the N vertices rather than over pairs, for the same bits (the sum of
    two products is the two-element row sum the (N, 2) form took)."""
    bisector = before + after
    length = np.hypot(bisector[0], bisector[1])
    # Opposite segments (a 180° turn) have no bisector: fall back to one side.
    flat = length < 1e-9
    bisector[:, flat] = before[:, flat]
    length[flat] = 1.0
    bisector /= length
    cos_half = np.abs(bisector[0] * after[0] + bisector[1] * after[1])
    return bisector / np.maximum(cos_half, 1.0 / MAX_MITER)


def _all_side_polylines(curves, scale: float):
    """Both sides of all curves as polylines, concatenated curve by curve, left
    side then right: every step is elementwise or a per-curve gather, so
    batching changes no bit against a loop over curves.

    Returns
    -------
    points : (2, N) float64
        Vertex ``x`` and ``y`` rows (planar: see :func:`_lerp`).
    colors : (3, N) float64
        Vertex colour rows.
    lengths : (P,) int64
        Vertices of each polyline, in order.
    None when no curve has two distinct vertices.
    """
    curves = list(curves)
    if not curves:
        return None
    counts = np.fromiter((len(c.points) for c in curves), np.int64, len(curves))
    model_pts = np.vstack([c.points for c in curves])
    # Curve.closed of every curve at once (the property costs µs per curve)
    ends = np.cumsum(counts)
    model_closed = (counts > 2) & np.all(model_pts[ends - counts] == model_pts[ends - 1], axis=1)
    pts = np.ascontiguousarray(to_render_coords(model_pts, scale).T)
    left = np.vstack([c.left for c in curves]).T      # views of fresh stacks
    right = np.vstack([c.right for c in curves]).T
    cid = np.repeat(np.arange(len(curves)), counts)
    first = np.zeros(len(cid), bool)
    first[np.cumsum(counts) - counts] = True
    # drop repeated consecutive vertices (the first of each curve stays)
    keep = first.copy()
    moved = np.diff(pts, axis=1) != 0
    keep[1:] |= moved[0] | moved[1]
    if not keep.all():              # (boolean indexing costs even when it keeps all)
        pts, left, right, cid = pts[:, keep], left[:, keep], right[:, keep], cid[keep]
    n = np.bincount(cid, minlength=len(curves))
    good = n >= 2
    if not good.all():
        sel = good[cid]
        pts, left, right, cid = pts[:, sel], left[:, sel], right[:, sel], cid[sel]
        n = n[good]
    if len(n) == 0:
        return None
    cid = np.repeat(np.arange(len(n)), n)          # renumbered: curves with ≥ 2 vertices
    end = np.cumsum(n)
    start = end - n
    a, b = pts[:, start], pts[:, end - 1]
    near = np.all(np.abs(a - b) <= 1e-8 + 1e-5 * np.abs(b), axis=0)   # np.allclose
    closed = model_closed[good] & (n > 2) & near
    # a closed curve's last vertex (and colours) become copies of its first
    last = end[closed] - 1
    for rows in (pts, left, right):
        rows[:, last] = rows[:, start[closed]]
    # mitred normals per vertex (as side_normals): closed curves use their
    # vertices without the repeated last one and repeat normal 0 there
    idx = np.arange(len(cid))
    local = idx - start[cid]
    m = n - closed                                 # vertices entering the normals
    is_last = local == m[cid] - 1                  # last vertex entering the normals
    seg = pts[:, np.minimum(idx + 1, len(idx) - 1)] - pts
    seg /= np.maximum(np.hypot(seg[0], seg[1]), 1e-12)
    seg_n = np.stack([seg[1], -seg[0]])            # valid where local < m − 1
    c_closed = closed[cid]
    first_seg = start[cid]
    last_seg = start[cid] + m[cid] - 2
    before = seg_n[:, np.where(local >= 1, idx - 1, np.where(c_closed, last_seg, first_seg))]
    after = seg_n[:, np.where(is_last | (local >= m[cid]), np.where(c_closed, first_seg, last_seg),
                              idx)]
    normals = _mitre_planar(before, after)
    normals[:, last] = normals[:, start[closed]]
    # both sides of every curve as polylines, interleaved curve by curve;
    # vertex v of side k is column k·N + v of the side arrays
    side_pts = np.hstack([pts + SIDE_OFFSET * normals, pts + -1.0 * SIDE_OFFSET * normals])
    side_rgb = np.hstack([left, right])
    poly_start = np.repeat(start, 2)              # per polyline (curve j: 2j left, 2j+1 right)
    poly_n = np.repeat(n, 2)
    poly_side = np.tile([0, 1], len(n))
    order = (poly_side.repeat(poly_n) * len(idx)
             + np.repeat(poly_start, poly_n) + _ranges(poly_n))
    return side_pts[:, order], side_rgb[:, order], poly_n


def _ranges(lengths: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(k)`` for each ``k`` of ``lengths``."""
    total = int(lengths.sum())
    return np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)


def _sample_polylines(pts: np.ndarray, lengths: np.ndarray, shape):
    """Samples every ≤ SAMPLE_STEP px along consecutive polylines (``lengths`` vertices
    each, ``pts`` (2, N) planar) concatenated.  Each polyline's last vertex is a
    segment of length 0 to itself: one sample at t = 0, which is the vertex exactly.

    Only the part of each segment within :data:`CLIP_MARGIN` px of the render
    of ``shape`` (H, W) is sampled (samples off the render claim nothing), so
    the work is bounded by the render's size, not by the curves' length; a
    segment wholly outside gets one sample, at its first vertex.

    Returns
    -------
    a, b : (S,) int64
        The vertices each sample lies between ...
    t : (S,) float64
        ... and where: the sample is ``v[a]·(1 − t) + v[b]·t`` of any per-vertex
        quantity ``v`` (see :func:`_lerp`).

    Raises
    ------
    InputError
        If the samples would exceed :data:`MAX_SAMPLES_PER_PIXEL` per pixel of
        the render (plus :data:`SAMPLE_BUDGET_FLOOR`), before allocating them.
    """
    nxt = np.arange(1, pts.shape[1] + 1)
    nxt[np.cumsum(lengths) - 1] -= 1
    step = pts[:, nxt] - pts
    seg_len = np.hypot(*step)
    n = np.maximum(np.ceil(seg_len / SAMPLE_STEP).astype(np.int64), 1)
    # Of each segment's samples j/n, keep those from just before it enters the
    # clip box to just after it leaves: the others are off the render, so the
    # result is exactly that of sampling the whole segment.
    t0, t1 = _clip_to_render(pts, step, shape)
    first = np.zeros_like(n)
    count = n.copy()
    cut = ~((t0 == 0.0) & (t1 == 1.0))
    if cut.any():
        nc = n[cut]
        lo = np.clip(np.floor(t0[cut] * nc) - 1, 0, nc - 1).astype(np.int64)
        hi = np.clip(np.ceil(t1[cut] * nc) + 1, 0, nc - 1).astype(np.int64)
        empty = t0[cut] > t1[cut]
        first[cut] = np.where(empty, 0, lo)
        count[cut] = np.where(empty, 1, np.maximum(hi - lo + 1, 1))
    total = int(count.sum())
    budget = MAX_SAMPLES_PER_PIXEL * shape[0] * shape[1] + SAMPLE_BUDGET_FLOOR
    if total > budget:
        raise InputError(f"the curves need {total} samples on this {shape[1]}×{shape[0]} "
                         f"render, more than the limit of {budget} ({MAX_SAMPLES_PER_PIXEL} "
                         "per pixel): too many or too long curves inside the image")
    check_memory(JOB_BASE_BYTES + BYTES_PER_SAMPLE * total, f"rasterizing {total} curve samples")
    a = np.repeat(np.arange(len(nxt)), count)
    start = np.cumsum(count) - count
    t = (np.arange(total) - np.repeat(start - first, count)) / np.repeat(n, count)
    return a, nxt[a], t


def _clip_to_render(p: np.ndarray, d: np.ndarray, shape):
    """Parameters ``[t0, t1]`` of the part of each segment ``p + t·d`` (t in [0, 1],
    (2, N) planar) within :data:`CLIP_MARGIN` px of the render's pixel centres
    (Liang–Barsky); ``t0 > t1`` where no part is."""
    h, w = shape
    t0, t1 = np.zeros(p.shape[1]), np.ones(p.shape[1])
    for axis, size in ((0, w), (1, h)):
        lo, hi = -CLIP_MARGIN, size - 1 + CLIP_MARGIN
        pa, da = p[axis], d[axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - pa) / da, (hi - pa) / da
        flat = da == 0
        inside = (pa >= lo) & (pa <= hi)
        enter = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
        leave = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
        np.maximum(t0, enter, out=t0)
        np.minimum(t1, leave, out=t1)
    return t0, t1


def _lerp(v: np.ndarray, a: np.ndarray, b: np.ndarray, t: np.ndarray, s: np.ndarray):
    """``v[a]·s + v[b]·t`` of a 1-D per-vertex ``v`` (``s`` is ``1 − t``).

    One coordinate or channel at a time: over (S, 2) or (S, 3) arrays numpy's
    inner loops run two or three elements long, several times slower, for the
    same bits."""
    return v[a] * s + v[b] * t


def _pixel_slots(index: np.ndarray, size: int):
    """Which of ``size`` pixels the flat indices ``index`` hit, those pixels
    (ascending), and the slot of each entry among them: what
    ``np.unique(index, return_inverse=True)`` gives, numbered through a dense
    mask and label grid instead of a sort (about twice as fast for the ~10⁵
    samples of a 1024² render)."""
    hit = np.zeros(size, dtype=bool)
    hit[index] = True
    pixels = np.flatnonzero(hit)
    label = np.empty(size, dtype=np.int32)      # size ≤ MAX_PIXELS + 1 < 2³¹
    label[pixels] = np.arange(len(pixels), dtype=np.int32)
    return hit, pixels, label[index].astype(np.intp)   # what bincount takes


#: Bits of :func:`rasterize_base`'s ``sides``: which side's chain claims a curve pixel.
LEFT_SIDE, RIGHT_SIDE = 1, 2


def rasterize_base(pvg, scale: float = 1.0, sides: bool = False):
    """Dirichlet mask and values of the diffusion curves.

    Parameters
    ----------
    pvg : HierarchicalPVG
    scale : float
    sides : bool
        Also return which side claims each curve pixel.

    Returns
    -------
    mask : (H, W) bool
    values : (H, W, 3) float32
    sides : (H, W) uint8, only with ``sides=True``
        :data:`LEFT_SIDE` | :data:`RIGHT_SIDE` bits of the chains that claim
        the pixel (both bits where the two sides' chains meet), 0 off the mask.
    """
    h, w = scaled_shape(pvg, scale)
    check_job_memory((h, w), RASTERIZE_BYTES_PER_PIXEL, "rasterizing")
    polylines = _all_side_polylines(pvg.curves, scale)
    values = np.zeros((h, w, 3), dtype=np.float32)
    if polylines is None:
        mask = np.zeros((h, w), dtype=bool)
        return (mask, values, np.zeros((h, w), np.uint8)) if sides else (mask, values)
    pts, colors, lengths = polylines
    a, b, t = _sample_polylines(pts, lengths, (h, w))
    s = 1 - t
    col = np.rint(_lerp(pts[0], a, b, t, s)).astype(np.int64)
    row = np.rint(_lerp(pts[1], a, b, t, s)).astype(np.int64)
    n_pix = h * w
    index = row * w + col
    off = (col < 0) | (col >= w) | (row < 0) | (row >= h)
    if off.any():
        # Samples off the render claim one extra pixel past the last, dropped
        # below: cheaper than removing them from every per-sample array, and
        # the other pixels' sums see the same samples in the same order.
        index[off] = n_pix
    # A pixel hit by several samples of the same side just repeats that
    # side's colour; the mean also resolves (rare) claims by different sides.
    # Sums over the hit pixels only; bincount adds each pixel's samples in
    # input order, as over the whole grid.
    hit, pixels, slot = _pixel_slots(index, n_pix + 1)
    count = np.bincount(slot, minlength=len(pixels))
    mean = np.empty((len(pixels), 3), dtype=np.float32)
    for ch in range(3):
        rgb = _lerp(colors[ch], a, b, t, s)
        # the float64 mean, rounded to float32 on output
        np.divide(np.bincount(slot, weights=rgb, minlength=len(pixels)), count,
                  out=mean[:, ch], casting="same_kind")
    on = len(pixels) - int(hit[n_pix])             # the extra pixel sorts last
    _as_pixels(values)[pixels[:on]] = _as_pixels(mean[:on])
    mask = hit[:n_pix].reshape(h, w)
    if not sides:
        return mask, values
    # polylines alternate left, right curve by curve (see _all_side_polylines)
    right = (np.repeat(np.arange(len(lengths)), lengths)[a] & 1).astype(np.float64)
    n_right = np.bincount(slot, weights=right, minlength=len(pixels))
    bits = np.where(n_right > 0, RIGHT_SIDE, 0) | np.where(n_right < count, LEFT_SIDE, 0)
    side_map = np.zeros(n_pix, np.uint8)
    side_map[pixels[:on]] = bits[:on]
    return mask, values, side_map.reshape(h, w)


def _as_pixels(a: np.ndarray) -> np.ndarray:
    """A C-contiguous (..., 3) float32 array as a 1-D array of 12-byte pixels:
    numpy's fancy indexing then moves each pixel as one item rather than as
    three floats, 1.5× faster for the same bytes."""
    return a.reshape(-1).view("V12")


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
    dist_canvas = canvas            # distanceTransform does not write its input
    if x0 == 0 or y0 == 0 or x1 == w or y1 == h:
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
    return RegionPattern(int(y0), int(x0), support, _ring_pattern(support, inner, laplacian))


def _ring_pattern(support, inner, laplacian):
    """``−P/|Ω′|`` on Ω′ (``inner`` ⊆ ``support``), ``+P/|Ω∖Ω′|`` on the ring,
    zero elsewhere: (h, w, 3) float32, all zero when the ring is empty."""
    shape = support.shape + (3,)
    n_inner = np.count_nonzero(inner)
    n_ring = np.count_nonzero(support) - n_inner
    if n_ring == 0:
        return np.zeros(shape, dtype=np.float32)
    p = np.asarray(laplacian, dtype=np.float64)
    # Each pixel's label (0 outside Ω, 1 on Ω′, 2 on the ring) looked up in a
    # table per channel: 10× faster than numpy's boolean assignment of a
    # 3-vector, and 1.7× faster than one three-channel look-up.
    table = np.zeros((3, 256), dtype=np.float32)
    table[:, 1] = (-p / n_inner).astype(np.float32)
    table[:, 2] = (p / n_ring).astype(np.float32)
    labels = support.view(np.uint8) * 2 - inner.view(np.uint8)
    return cv2.merge([cv2.LUT(labels, table[ch]) for ch in range(3)]).reshape(shape)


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


def apply_middle(f: np.ndarray, pvg, kinds, scale: float = 1.0, cache=None,
                 log=None) -> np.ndarray:
    """Apply the rendered middle-level regions onto a top-level Laplacian.

    ``f`` (H×W×3 float32) is modified in place and returned; see the module
    docstring for the composition rules.  ``cache``: optional dict of region
    patterns kept between calls (the :class:`~pvgcl.renderer.Renderer` keeps
    one per system); after the call it holds only the patterns this call used.
    The result does not depend on it.  ``log``: optional list that receives,
    per step, ``((y0, y1, x0, x1), key)``: the box the step changes and what
    decides its effect there (the same key and the same steps before it, the
    same result; see :func:`changed_box_between`).
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    used = set()
    if cache is None:
        # Still share patterns within the call: an unedited region's origin
        # is its current state, so compensation and region use one pattern.
        return _apply_middle(f, pvg, kinds, scale, {}, used, log)
    try:
        return _apply_middle(f, pvg, kinds, scale, cache, used, log)
    finally:
        for key in [k for k in cache if k not in used]:
            del cache[key]


def changed_box_between(old_log, new_log):
    """The box ``(y0, y1, x0, x1)`` outside which two :func:`apply_middle`
    runs (their ``log``) onto the same top level give the same ``f``, or
    None where they give the same ``f``.

    Every step changes ``f`` only inside its box, and the steps up to the
    first that differs give the same ``f``.  From there on, additive steps
    commute, so the steps that differ (as multisets) bound the difference;
    if an alpha blend follows, every later step's box counts."""
    old = [entry[:2] for entry in old_log]
    new = [entry[:2] for entry in new_log]
    first = next((i for i, (a, b) in enumerate(zip(old, new)) if a != b), min(len(old), len(new)))
    old, new = old[first:], new[first:]
    if not old and not new:
        return None
    if any(key[2] == "alpha" for _, key in old + new):
        boxes = [box for box, _ in old + new]
    else:
        from collections import Counter
        boxes = [box for box, _ in (Counter(old) - Counter(new)) + (Counter(new) - Counter(old))]
        if not boxes:
            return None
    y0, x0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
    y1, x1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
    return y0, y1, x0, x1


def rendered_regions(pvg, kinds) -> list:
    """The regions of ``pvg`` that ``kinds`` (a frozenset from
    :func:`parse_levels`) renders, in list order; none means
    :func:`apply_middle` leaves ``f`` as it is."""
    return [r for r in pvg.regions if REGION_KIND_OF[r.kind] in kinds]


def _apply_middle(f, pvg, kinds, scale, cache, used, log=None):
    regions = rendered_regions(pvg, kinds)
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
                a = weight * region.origin["opacity"]
                _add_into(f[pat.window], a * pat.pattern, subtract=True)
                _log_step(log, pat, a, "subtract")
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
            _add_into(window, a * pat.pattern)
        _log_step(log, pat, a, "alpha" if region.blend == "alpha" else "add")
    return f


def _log_step(log, pat, weight, mode):
    """One step of :func:`apply_middle`'s ``log``: its box, its key (the
    pattern by identity: cached patterns are shared, a changed region gets a
    new one), and the pattern itself, which keeps that identity unique while
    the log lives."""
    if log is not None:
        rows, cols = pat.window
        log.append(((rows.start, rows.stop, cols.start, cols.stop),
                    (id(pat), float(weight), mode), pat))


def _add_into(window: np.ndarray, term: np.ndarray, subtract: bool = False):
    """``window += term`` (``-=`` with ``subtract``) in place.

    For float32 through OpenCV, which adds into the strided window of ``f``
    several times faster than numpy, with the same IEEE float32 sums."""
    if window.dtype != np.float32 or term.dtype != np.float32:
        if subtract:
            window -= term
        else:
            window += term
        return
    out = (cv2.subtract if subtract else cv2.add)(window, term, dst=window)
    if out is not window:                   # OpenCV could not write in place
        window[...] = out


def _compensation_weight(pvg, kinds) -> float:
    residual = pvg.fields.get("residual")
    if "rpr" not in kinds or residual is None or not residual.enabled:
        return 0.0
    return residual.coefficient


# ---------------------------------------------------------------------- top
def top_laplacian(pvg, kinds, scale: float = 1.0) -> np.ndarray:
    """The top-level part of ``f``: ``Σ coefficient·field`` of the rendered fields.

    At ``scale ≠ 1`` each field is regenerated on the render grid from its
    potential (:mod:`pvgcl.regrid`): the potential is resized (Lanczos with
    back-projection when enlarging, area averaging when reducing) and its
    5-point Laplacian taken on the render grid.

    Returns
    -------
    (H, W, 3) float32
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    fields = list(_rendered_fields(pvg, kinds))
    if (h, w) != pvg.shape and fields:
        from .regrid import Resize, field_sources, regrid_field
        sources = field_sources(pvg, [f.name for f in fields])
        grid = Resize((h, w))
        terms = [(np.float32(f.coefficient), regrid_field(sources[f.name], grid)[0])
                 for f in fields]
    else:
        terms = [(np.float32(f.coefficient), f.laplacian) for f in fields]
    return _sum_of_products(terms, (h, w, 3), from_zero=True)


#: float32 elements per step of :func:`_sum_of_products` (256 KiB, well inside L2).
_CHUNK = 1 << 16


def _sum_of_products(terms, shape, from_zero: bool):
    """``Σ c·a`` over ``terms`` (pairs of a float32 scalar and a float32 array
    of ``shape``), added left to right: ``0 + c₁a₁ + c₂a₂ + …`` with
    ``from_zero``, else ``c₁a₁ + c₂a₂ + …``.

    The same float32 operations in the same order as whole-array numpy
    (``f = zeros; f += c·a`` per term), but evaluated a cache-sized chunk at a
    time, so that each product and partial sum stays in cache instead of
    taking one pass over memory each (2× faster for one 1024² field).
    Without terms, zeros.
    """
    if not terms:
        return np.zeros(shape, dtype=np.float32)
    out = np.empty(shape, dtype=np.float32)
    flat = out.reshape(-1)
    parts = [(c, np.ascontiguousarray(a).reshape(-1)) for c, a in terms]
    scratch = np.empty(min(_CHUNK, flat.size), dtype=np.float32)
    for i in range(0, flat.size, _CHUNK):
        chunk = flat[i:i + _CHUNK]
        tmp = scratch[:len(chunk)]
        if from_zero:
            chunk.fill(0.0)
        for k, (c, a) in enumerate(parts):
            if k == 0 and not from_zero:
                np.multiply(c, a[i:i + _CHUNK], out=chunk)
            else:
                np.multiply(c, a[i:i + _CHUNK], out=tmp)
                chunk += tmp
    return out


def _rendered_fields(pvg, kinds):
    for name, field in pvg.fields.items():
        if FIELD_KIND_OF[name] in kinds and field.enabled and field.coefficient != 0:
            yield field


def top_boundary(pvg, kinds, scale: float = 1.0, base=None):
    """The top level's colour offsets on curve pixels, ``Σ coefficient·boundary``.

    At ``scale ≠ 1`` they are regenerated for the curve pixels of the render
    grid (:func:`pvgcl.regrid.regrid_field`), which needs that grid's
    base level: ``base`` is :func:`rasterize_base`'s ``(mask, values,
    sides)`` at ``scale`` (computed when not given).  Returns ``None`` when
    no rendered field has a boundary.

    Returns
    -------
    (H, W, 3) float32 or None
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    fields = [f for f in _rendered_fields(pvg, kinds) if f.boundary is not None]
    if not fields:
        return None
    if (h, w) == pvg.shape:
        terms = [(np.float32(f.coefficient), f.boundary) for f in fields]
    else:
        from .regrid import Resize, field_sources, regrid_field
        if base is None:
            base = rasterize_base(pvg, scale, sides=True)
        sources = field_sources(pvg, [f.name for f in fields])
        grid = Resize((h, w))
        terms = [(np.float32(f.coefficient),
                  regrid_field(sources[f.name], grid, base, laplacian=False)[1]) for f in fields]
    return _sum_of_products(terms, (h, w, 3), from_zero=False)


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
    if not isinstance(pvg, HierarchicalPVG):
        raise InputError(f"rasterize() needs a HierarchicalPVG, got {type(pvg).__name__}")
    kinds = parse_levels(levels)
    base = rasterize_base(pvg, scale, sides=scaled_shape(pvg, scale) != pvg.shape)
    mask, values = base[:2]
    offsets = top_boundary(pvg, kinds, scale, base=base if len(base) == 3 else None)
    if offsets is not None:
        add_on_mask(values, offsets, mask)
    f = apply_middle(top_laplacian(pvg, kinds, scale), pvg, kinds, scale)
    zero_on_mask(f, mask)
    return DiscreteSystem(mask, values, f)


# The two masked updates below go through OpenCV's per-pixel masks: numpy's
# boolean indexing of (H, W, 3) arrays by an (H, W) mask gathers and scatters
# 3-vectors, 4-15× slower (15 ms for the offsets of a 1024² render).
def add_on_mask(values: np.ndarray, offsets: np.ndarray, mask: np.ndarray):
    """``values[mask] += offsets[mask]`` in place (the same float32 sums).

    Parameters
    ----------
    values, offsets : (H, W, 3) float32
    mask : (H, W) bool
    """
    if not (values.dtype == offsets.dtype == np.float32 and values.flags.c_contiguous):
        values[mask] += offsets[mask]
        return
    out = cv2.add(values, offsets, dst=values, mask=_cv_mask(mask))
    if out is not values:                   # OpenCV could not write in place
        values[...] = out


def zero_on_mask(f: np.ndarray, mask: np.ndarray):
    """``f[mask] = 0`` in place for an (H, W, 3) float32 ``f`` and (H, W) bool ``mask``."""
    if not (f.dtype == np.float32 and f.flags.c_contiguous):
        f[mask] = 0.0
        return
    # AND with all-zero bits writes +0.0 whatever the value (x − x would not, for inf)
    out = cv2.bitwise_and(f, (0.0, 0.0, 0.0, 0.0), dst=f, mask=_cv_mask(mask))
    if out is not f:
        f[...] = out


def _cv_mask(mask: np.ndarray) -> np.ndarray:
    """A bool mask as the 8-bit mask OpenCV takes (a view when contiguous)."""
    return np.ascontiguousarray(mask).view(np.uint8)
