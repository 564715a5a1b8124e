"""The base level's Dirichlet pixels: diffusion curves rasterized per side.

Each side of a curve is the polyline offset by :data:`SIDE_OFFSET` pixels
along its (mitred) normal, sampled every :data:`SAMPLE_STEP` pixels and
rounded to pixel centres, which yields an 8-connected chain per side.  An
8-connected chain cannot be crossed by the 4-neighbour couplings of the
5-point stencil, so one side's colour cannot leak to the other.  Pixels
claimed several times take the mean of the claims.
"""
from __future__ import annotations

import weakref

import numpy as np

from ._validate import JOB_BASE_BYTES, RASTERIZE_BYTES_PER_PIXEL, check_job_memory, check_memory
from .errors import InputError
from .render_grid import scaled_shape, to_render_coords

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

#: ``"last"``: ``(weakref to the PVG, (base version, scale, sides), result)`` of the
#: last :func:`rasterize_base` (replaced whole: the renderer calls it from a thread).
_LAST_BASE: dict = {}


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

    The arrays are read-only: the last result is kept, and returned again while
    ``pvg``'s base level is unchanged (``pvg.version("base")``), so that the
    vectorizer, ``pvgcl.save`` and a render of the same PVG rasterize it once.
    """
    key = (pvg.version("base"), float(scale), bool(sides))
    last = _LAST_BASE.get("last")
    if last is not None and last[0]() is pvg and last[1] == key:
        return last[2]
    result = _rasterize(pvg, scale, sides)
    for array in result:
        array.setflags(write=False)
    _LAST_BASE["last"] = (weakref.ref(pvg), key, result)
    return result


def _rasterize(pvg, scale, sides):
    """:func:`rasterize_base` without its cache."""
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
