"""Diffusion curves from probability edges (paper §4): trace, colour, label.

Steps
-----
1. :func:`trace_chains`: thin the edge pixels to one pixel, remove the
   staircase corners thinning leaves (so every chain pixel has at most two
   neighbours), cut the skeleton at its junctions (crossing number ≥ 3) and
   walk each piece into an ordered pixel chain; chain ends adjacent to a
   junction take the junction pixel, so curves meet instead of leaving gaps
   colour could leak through.  Pieces that return to their start are loops.
2. :func:`extract_curves`: drop short chains; split each at the changes of
   its DC-mask membership (the paper uses ``I_e`` for geometry edits and
   ``I_e ∩ I_m`` for colour and light edits, so ``in_mask`` must be exact
   per curve); keep the strongest curves within a length budget; sample the
   boundary colours (:func:`side_colors`); simplify geometry and colours
   together (:func:`simplify`); label each curve from the parsing map.
3. :func:`add_curves` puts the :class:`CurveSpec` list into a PVG.

Coordinates are the model's: point ``(x, y) = (col, row)``; the left side of
a curve is along ``(dy, −dx)`` walking from its first vertex to its last.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage as ndi

from ..errors import InputError
from .parsing import CURVE_LABEL_PRIORITY, curve_label

#: 8-neighbour offsets (dy, dx), clockwise from north; 4-neighbours at even k.
OFFSETS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))
#: Douglas–Peucker tolerance of the geometry, pixels.
GEOMETRY_TOLERANCE = 0.75
#: Largest error of the linearly interpolated boundary colours between kept
#: vertices (RGB in [0, 1], per channel).
COLOR_TOLERANCE = 0.03
#: Shortest kept curve as a fraction of the image diagonal (≥ MIN_LENGTH_PX).
MIN_LENGTH_FRACTION = 0.012
MIN_LENGTH_PX = 6.0
#: Total curve length budget as a fraction of the pixel count (two sides ⇒
#: about twice as many Dirichlet pixels).
LENGTH_BUDGET = 0.02
#: Side-colour search: offsets from the curve, pixels, and the farthest one as
#: a fraction of the diagonal (at least SIDE_MIN_REACH).
SIDE_NEAREST = 1.0
SIDE_STEP = 0.5
SIDE_REACH_FRACTION = 0.004
SIDE_MIN_REACH = 3.0
#: Small preference for near samples when gradients tie (per pixel of offset,
#: relative to the median gradient).
SIDE_DISTANCE_PENALTY = 0.02
#: Robust filtering of the colours along the curve: median then mean, vertices.
COLOR_MEDIAN_WINDOW = 9
COLOR_MEAN_WINDOW = 5
#: Tangent estimate: chain points this far either side.
TANGENT_SPAN = 2
#: A curve point is in the DC mask when I_m exceeds this within MASK_REACH px.
MASK_LEVEL = 0.05
MASK_REACH = 2
#: Mask runs shorter than this (pixels) merge into their neighbours.
MASK_MIN_RUN = 12
#: Masks with more 2×2 blocks than this fraction of their pixels are thick:
#: they are thinned by Zhang–Suen before the sparse clean-up.
THICK_FRACTION = 0.05
#: Label sampling offset from the curve, pixels (both sides).
LABEL_OFFSET = 3.0


@dataclass
class CurveSpec:
    """One diffusion curve ready for :meth:`HierarchicalPVG.add_curve`.

    Attributes
    ----------
    points : (N, 2) float64
        Vertices ``(x, y)``; closed curves repeat the first vertex last.
    left, right : (N, 3) float64
        RGB in [0, 1] on the left (``(dy, −dx)``) and right side per vertex.
    label : str
        Semantic part (:data:`pvgcl.model.CURVE_LABELS`).
    in_mask : bool
        Whether the curve lies in the DC mask ``I_m``.
    strength : float
        Mean edge strength along the curve (for ranking; not stored in the PVG).
    side_labels : (str, str) or (None, None)
        The part on the left and on the right side.
    """

    points: np.ndarray
    left: np.ndarray
    right: np.ndarray
    label: str = "skin"
    in_mask: bool = True
    strength: float = 0.0
    side_labels: tuple = (None, None)

    @property
    def closed(self) -> bool:
        return len(self.points) > 2 and bool(np.all(self.points[0] == self.points[-1]))

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.points, axis=0).T).sum())


# ------------------------------------------------------------------- tracing
def _shifted(mask: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``out[y, x] = mask[y + dy, x + dx]`` with False outside."""
    h, w = mask.shape
    out = np.zeros_like(mask)
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    out[yd, xd] = mask[ys, xs]
    return out


def _neighbours(mask: np.ndarray) -> list:
    return [_shifted(mask, dy, dx) for dy, dx in OFFSETS]


def _prune_staircases(skel: np.ndarray) -> np.ndarray:
    """Remove corner pixels whose two 4-neighbours already touch diagonally.

    A pixel with, e.g., its north and east neighbours set is redundant when
    its south-west neighbour is clear: every other neighbour touches north or
    east.  Candidates are re-checked and removed in four passes, one per
    pixel-parity class (row % 2, col % 2): pixels of one class are never
    8-neighbours, so removing them together cannot disconnect a chain.
    """
    skel = skel.copy()
    nb = _neighbours(skel)
    # (first 4-neighbour, second 4-neighbour, opposite diagonal) as OFFSETS indices
    corners = ((0, 2, 5), (2, 4, 7), (4, 6, 1), (6, 0, 3))
    cand = np.zeros_like(skel)
    for a, b, opp in corners:
        cand |= skel & nb[a] & nb[b] & ~nb[opp]
    ys, xs = np.nonzero(cand)
    if len(ys) == 0:
        return skel
    pad = np.pad(skel, 1)
    py, px = ys + 1, xs + 1
    parity = (ys % 2) * 2 + (xs % 2)
    for cls in range(4):
        sel = parity == cls
        y, x = py[sel], px[sel]
        ring = [pad[y + dy, x + dx] for dy, dx in OFFSETS]
        remove = np.zeros(len(y), bool)
        for a, b, opp in corners:
            remove |= ring[a] & ring[b] & ~ring[opp]
        pad[y[remove], x[remove]] = False
    return pad[1:-1, 1:-1]


def _crossings(skel: np.ndarray, nb=None) -> np.ndarray:
    """Number of background→foreground transitions around each pixel's 8-ring."""
    nb = _neighbours(skel) if nb is None else nb
    count = np.zeros(skel.shape, np.uint8)
    for k in range(8):
        count += (~nb[k] & nb[(k + 1) % 8]).astype(np.uint8)
    return count


def _ring_components() -> np.ndarray:
    """8-connected components of the set pixels of each 8-bit ring code.

    Bit k of a code is the neighbour ``OFFSETS[k]``; ring neighbours k, k±1
    touch, and so do the 4-neighbours k, k±2 (north and east are diagonal
    neighbours of each other).
    """
    table = np.zeros(256, np.uint8)
    for code in range(256):
        on = [k for k in range(8) if code >> k & 1]
        seen, count = set(), 0
        for start in on:
            if start in seen:
                continue
            count += 1
            stack = [start]
            while stack:
                k = stack.pop()
                if k in seen:
                    continue
                seen.add(k)
                steps = (1, -1, 2, -2) if k % 2 == 0 else (1, -1)
                stack.extend((k + d) % 8 for d in steps if (code >> ((k + d) % 8)) & 1)
        table[code] = count
    return table


_RING_COMPONENTS = _ring_components()
_RING_WEIGHTS = (1 << np.arange(8)).astype(np.int64)


def _thin_sparse(mask: np.ndarray, max_passes: int = 64) -> np.ndarray:
    """Thin the thick spots of a mostly one-pixel-wide mask.

    Only pixels of fully set 2×2 blocks are candidates, so a clean NMS map
    costs a handful of sparse lookups.  A candidate is removed when it is a
    simple point (its set ring neighbours form one 8-connected piece and it
    has a clear 4-neighbour) and not an end (≥ 2 neighbours); the four
    pixel-parity classes are removed in turn (same-class pixels are never
    neighbours, so simultaneous removals keep the topology).  Repeats until
    no 2×2 block is left or nothing changes.
    """
    pad = np.pad(mask.astype(bool), 1)
    for _ in range(max_passes):
        block = pad[:-1, :-1] & pad[1:, :-1] & pad[:-1, 1:] & pad[1:, 1:]
        if not block.any():
            break
        cand = np.zeros_like(pad)
        cand[:-1, :-1] |= block
        cand[1:, :-1] |= block
        cand[:-1, 1:] |= block
        cand[1:, 1:] |= block
        ys, xs = np.nonzero(cand)
        parity = (ys % 2) * 2 + (xs % 2)
        changed = False
        for cls in range(4):
            sel = parity == cls
            y, x = ys[sel], xs[sel]
            y, x = y[pad[y, x]], x[pad[y, x]]
            ring = np.stack([pad[np.clip(y + dy, 0, pad.shape[0] - 1),
                                 np.clip(x + dx, 0, pad.shape[1] - 1)] for dy, dx in OFFSETS], 1)
            code = ring.astype(np.int64) @ _RING_WEIGHTS
            count = ring.sum(axis=1)
            border = ~(ring[:, 0] & ring[:, 2] & ring[:, 4] & ring[:, 6])
            remove = (_RING_COMPONENTS[code] == 1) & (count >= 2) & border
            if remove.any():
                pad[y[remove], x[remove]] = False
                changed = True
        if not changed:
            break
    return pad[1:-1, 1:-1]


def skeleton(mask) -> np.ndarray:
    """One-pixel-wide, staircase-free skeleton of a binary mask, (H, W) bool.

    Masks that are thin already except for a few thick spots (NMS edges) are
    thinned sparsely; anything thicker goes through Zhang–Suen
    (``cv2.ximgproc.thinning``) first.
    """
    m = np.asarray(mask).astype(bool)
    if not m.any():
        return m.copy()
    block = m[:-1, :-1] & m[1:, :-1] & m[:-1, 1:] & m[1:, 1:]
    if block.sum() > THICK_FRACTION * m.sum():
        m = cv2.ximgproc.thinning(m.astype(np.uint8) * 255,
                                  thinningType=cv2.ximgproc.THINNING_ZHANGSUEN) > 0
    return _prune_staircases(_thin_sparse(m))


def trace_chains(mask):
    """Ordered pixel chains of a binary edge mask.

    Parameters
    ----------
    mask : (H, W) bool array_like

    Returns
    -------
    list of (ndarray, bool)
        ``(rows_cols, closed)``: ``rows_cols`` is an (N, 2) int array of
        ``[row, col]`` pixels in walking order; ``closed`` says that the last
        pixel touches the first (a loop; the first pixel is not repeated).
    """
    skel = skeleton(mask)
    h, w = skel.shape
    if not skel.any():
        return []
    nb = _neighbours(skel)
    degree = np.sum(nb, axis=0)
    junction = skel & ((_crossings(skel, nb) >= 3) | (degree >= 4))
    body = skel & ~junction
    pad = np.pad(body, 1)
    ys, xs = np.nonzero(pad)
    m = len(ys)
    if m == 0:
        return []
    index = np.full(pad.shape, -1, np.int64)
    index[ys, xs] = np.arange(m)
    # 4-neighbours first so that the walk prefers straight steps.
    order = (0, 2, 4, 6, 1, 3, 5, 7)
    nbrs = np.stack([index[ys + OFFSETS[k][0], xs + OFFSETS[k][1]] for k in order], axis=1)
    valid_first = np.argsort(nbrs < 0, axis=1, kind="stable")
    nbrs = np.take_along_axis(nbrs, valid_first, axis=1)
    deg = (nbrs >= 0).sum(axis=1)
    na, nb2 = nbrs[:, 0].tolist(), nbrs[:, 1].tolist()
    visited = bytearray(m)

    def follow(start):
        path = [start]
        visited[start] = 1
        cur = start
        while True:
            a, b = na[cur], nb2[cur]
            if a >= 0 and not visited[a]:
                cur = a
            elif b >= 0 and not visited[b]:
                cur = b
            else:
                return path
            visited[cur] = 1
            path.append(cur)

    pieces = []
    for s in np.nonzero(deg <= 1)[0].tolist():
        if not visited[s]:
            pieces.append(follow(s))
    for s in range(m):
        if not visited[s]:
            pieces.append(follow(s))
    jpad = np.pad(junction, 1)
    # All pieces at once: one (row, col) array sliced per piece; loops are
    # pieces of > 2 pixels whose ends touch; open pieces' ends take an
    # adjacent junction pixel (4-neighbours first).
    lengths = np.fromiter((len(piece) for piece in pieces), np.int64, len(pieces))
    flat = np.fromiter(itertools.chain.from_iterable(pieces), np.int64, int(lengths.sum()))
    rc_all = np.stack([ys[flat] - 1, xs[flat] - 1], axis=1)
    ends = np.cumsum(lengths)
    starts = ends - lengths
    head, tail = rc_all[starts], rc_all[ends - 1]
    closed = (lengths > 2) & (np.abs(head - tail).max(axis=1) <= 1)
    hits = []
    for end in (head, tail):
        found = np.zeros(len(end), bool)
        hit = np.zeros_like(end)
        for k in (0, 2, 4, 6, 1, 3, 5, 7):
            dy, dx = OFFSETS[k]
            new = ~found & jpad[end[:, 0] + 1 + dy, end[:, 1] + 1 + dx]
            hit[new] = end[new] + (dy, dx)
            found |= new
        hits.append((found & ~closed, hit))
    (h_found, h_hit), (t_found, t_hit) = hits
    chains = []
    for p_i in range(len(pieces)):
        rc = rc_all[starts[p_i]:ends[p_i]]
        if h_found[p_i] or t_found[p_i]:
            parts = [rc]
            if h_found[p_i]:
                parts.insert(0, h_hit[p_i:p_i + 1])
            if t_found[p_i]:
                parts.append(t_hit[p_i:p_i + 1])
            rc = np.vstack(parts)
        else:
            rc = rc.copy()
        chains.append((rc, bool(closed[p_i])))
    return chains


def chain_length(points: np.ndarray, closed: bool = False) -> float:
    """Length in pixels of a polyline (closed: including the closing segment)."""
    p = np.asarray(points, np.float64)
    if closed and len(p) > 1:
        p = np.vstack([p, p[:1]])
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def default_min_length(shape) -> float:
    """Shortest kept curve for an image size: MIN_LENGTH_FRACTION of the diagonal."""
    return max(MIN_LENGTH_PX, MIN_LENGTH_FRACTION * math.hypot(shape[0], shape[1]))


# ----------------------------------------------------------- simplification
def simplify(points, colors=None, tolerance=GEOMETRY_TOLERANCE, color_tolerance=COLOR_TOLERANCE):
    """Douglas–Peucker on a polyline, optionally keeping colours faithful too.

    A vertex is dropped only if the chord between its kept neighbours passes
    within ``tolerance`` pixels of it *and* the colours linearly interpolated
    along that chord (by arc length) are within ``color_tolerance`` of its
    own.  The first and last vertex are always kept (a closed polyline that
    repeats its first vertex stays closed).  The recursion runs level by
    level: every pass splits all segments whose worst vertex is out of
    tolerance at that vertex, with numpy over the whole polyline.

    Parameters
    ----------
    points : (N, 2) array_like
    colors : (N, C) array_like, optional
    tolerance, color_tolerance : float

    Returns
    -------
    (K,) int ndarray
        Indices of the kept vertices, increasing.
    """
    p = np.asarray(points, np.float64)
    if len(p) <= 2:
        return np.arange(len(p))
    c = None if colors is None else np.asarray(colors, np.float64)
    return _simplify_core(p, c, tolerance, color_tolerance, np.array([0, len(p) - 1]))


def _simplify_core(p, c, tolerance, color_tolerance, forced):
    n = len(p)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    keep = np.zeros(n, bool)
    keep[forced] = True
    # Only the segments split by the previous pass can split again (the
    # others keep their end vertices, hence their errors): each pass looks at
    # the vertices of those segments only, `idx`, which are whole segments in
    # increasing order.
    idx = np.arange(n)
    while True:
        kept = np.nonzero(keep)[0]
        seg = np.searchsorted(kept, idx, side="right") - 1
        seg = np.minimum(seg, len(kept) - 2)
        i, j = kept[seg], kept[seg + 1]
        a, b = p[i], p[j]
        chord = b - a
        length = np.hypot(chord[:, 0], chord[:, 1])
        rel = p[idx] - a
        cross = np.abs(chord[:, 0] * rel[:, 1] - chord[:, 1] * rel[:, 0])
        err = np.where(length > 1e-9, cross / np.maximum(length, 1e-9),
                       np.hypot(rel[:, 0], rel[:, 1])) / tolerance
        if c is not None:
            span = arc[j] - arc[i]
            t = np.where(span > 0, (arc[idx] - arc[i]) / np.where(span > 0, span, 1.0), 0.0)
            interp = c[i] + (c[j] - c[i]) * t[:, None]
            err = np.maximum(err, np.abs(c[idx] - interp).max(axis=1) / color_tolerance)
        err[keep[idx]] = 0.0
        # worst vertex of each segment (the first one on ties): seg is
        # sorted, so each segment's maximum is one reduceat away.
        run = np.ones(len(idx), bool)
        run[1:] = seg[1:] != seg[:-1]
        run_start = np.flatnonzero(run)
        seg_max = np.repeat(np.maximum.reduceat(err, run_start),
                            np.diff(np.append(run_start, len(idx))))
        cand = np.flatnonzero((err > 1.0) & (err == seg_max))
        if len(cand) == 0:
            return kept
        cseg = seg[cand]
        first = np.ones(len(cand), bool)
        first[1:] = cseg[1:] != cseg[:-1]
        keep[idx[cand[first]]] = True
        idx = idx[np.isin(seg, cseg[first])]


def _simplify_batch(items, tolerance, color_tolerance):
    """:func:`simplify` of many (points, colors) polylines in one pass."""
    if not items:
        return []
    lengths = [len(p) for p, _ in items]
    pts = np.vstack([p for p, _ in items])
    cols = np.vstack([c for _, c in items])
    ends = np.cumsum(lengths)
    starts = ends - np.asarray(lengths)
    keep = _simplify_core(pts, cols, tolerance, color_tolerance,
                          np.concatenate([starts, ends - 1]))
    return [keep[(keep >= a) & (keep < b)] - a for a, b in zip(starts, ends)]


def trace_curves(thin_mask, min_length=None, tolerance=GEOMETRY_TOLERANCE):
    """Polylines of a thin edge mask: trace, drop short pieces, simplify.

    Parameters
    ----------
    thin_mask : (H, W) bool array_like
        Edge pixels (e.g. :attr:`EdgeMap.thin`); thinned here again.
    min_length : float, optional
        Shortest kept polyline in pixels; default :func:`default_min_length`.
    tolerance : float
        Douglas–Peucker tolerance in pixels.

    Returns
    -------
    list of (N, 2) float64 ndarray
        Vertices ``(x, y)``; a closed loop repeats its first vertex last.
    """
    mask = np.asarray(thin_mask)
    if mask.ndim != 2:
        raise InputError(f"thin_mask must be a 2-D array, got shape {mask.shape}")
    if min_length is None:
        min_length = default_min_length(mask.shape)
    out = []
    for rc, closed in trace_chains(mask):
        xy = rc[:, ::-1].astype(np.float64)
        if closed:
            xy = np.vstack([xy, xy[:1]])
        if chain_length(xy) < min_length:
            continue
        out.append(xy[simplify(xy, tolerance=tolerance)])
    return out


# ------------------------------------------------------------ side colours
def _batch_normals(cores, closed_flags) -> np.ndarray:
    """Left normals ``(dy, −dx)`` for many dense polylines at once,
    concatenated in order: unit tangents from the points TANGENT_SPAN either
    side (wrapping round on closed polylines, clamped at open ends)."""
    lengths = np.fromiter((len(c) for c in cores), np.int64, len(cores))
    allp = np.vstack(cores)
    starts = np.cumsum(lengths) - lengths
    cid = np.repeat(np.arange(len(cores)), lengths)
    n = lengths[cid]
    i = np.arange(len(allp)) - starts[cid]
    closed = np.asarray(closed_flags, bool)[cid]
    k = TANGENT_SPAN
    fwd = np.where(closed, (i + k) % n, np.minimum(i + k, n - 1))
    bwd = np.where(closed, (i - k) % n, np.maximum(i - k, 0))
    t = allp[starts[cid] + fwd] - allp[starts[cid] + bwd]
    norm = np.hypot(t[:, 0], t[:, 1])
    bad = norm < 1e-9
    if bad.any():  # degenerate (two-point) chains: fall back to the chord
        for j in np.unique(cid[bad]):
            core = cores[j]
            chord = core[-1] - core[0]
            sel = bad & (cid == j)
            t[sel] = chord if np.hypot(*chord) > 0 else (1.0, 0.0)
        norm = np.hypot(t[:, 0], t[:, 1])
    t /= norm[:, None]
    return np.stack([t[:, 1], -t[:, 0]], axis=1)


def _window_index(lengths, closed_flags, window: int) -> np.ndarray:
    """(M, window) indices into the concatenated curves of the centred window
    of every point: wrapped on closed curves, clamped ("nearest") on open ones."""
    lengths = np.asarray(lengths, np.int64)
    starts = np.cumsum(lengths) - lengths
    cid = np.repeat(np.arange(len(lengths)), lengths)
    n = lengths[cid][:, None]
    i = (np.arange(int(lengths.sum())) - starts[cid])[:, None]
    off = np.arange(window) - window // 2
    j = i + off[None, :]
    closed = np.asarray(closed_flags, bool)[cid][:, None]
    j = np.where(closed, j % n, np.clip(j, 0, n - 1))
    return starts[cid][:, None] + j


def _filter_along_batch(values: np.ndarray, lengths, closed_flags) -> np.ndarray:
    """:func:`_filter_along` of many curves concatenated in ``values``.

    Curves of at least COLOR_MEDIAN_WINDOW points (nearly all) are filtered
    together with gathered windows (the same median and mean values as the
    scipy filters); shorter ones, whose windows shrink, one by one.
    """
    lengths = np.asarray(lengths, np.int64)
    closed_flags = np.asarray(closed_flags, bool)
    out = np.empty_like(values)
    starts = np.cumsum(lengths) - lengths
    big = lengths >= max(COLOR_MEDIAN_WINDOW, COLOR_MEAN_WINDOW)
    for j in np.flatnonzero(~big):
        a, b = starts[j], starts[j] + lengths[j]
        out[a:b] = _filter_along(values[a:b], bool(closed_flags[j]))
    if big.any():
        sel = np.concatenate([np.arange(starts[j], starts[j] + lengths[j])
                              for j in np.flatnonzero(big)])
        v = values[sel]
        lb, cb = lengths[big], closed_flags[big]
        windows = np.sort(v[_window_index(lb, cb, COLOR_MEDIAN_WINDOW)], axis=1)
        med = windows[:, COLOR_MEDIAN_WINDOW // 2]
        out[sel] = med[_window_index(lb, cb, COLOR_MEAN_WINDOW)].mean(axis=1)
    return out


def _sample(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of an H×W(×C) float32 image at (M, 2) points (x, y)."""
    m = len(xy)
    cols = _REMAP_COLS
    rows = max(1, -(-m // cols))
    maps = np.zeros((2, rows * cols), np.float32)
    maps[:, :m] = xy.T
    mx = maps[0].reshape(rows, cols)
    my = maps[1].reshape(rows, cols)
    out = cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return out.reshape(rows * cols, -1)[:m] if out.ndim == 3 else out.reshape(-1)[:m]


#: cv2.remap maps must stay below 32767 per side: sample in rows of this many.
_REMAP_COLS = 4096


def gradient_magnitude(image) -> np.ndarray:
    """Colour gradient magnitude ``sqrt(Σ_c |∇I_c|²)`` (Sobel, per pixel), H×W float32."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    g = cv2.multiply(gx, gx)
    g = cv2.add(g, cv2.multiply(gy, gy))
    if g.ndim == 3:
        g = cv2.transform(g, np.ones((1, g.shape[2]), np.float32))
    return cv2.sqrt(g)


def _filter_along(values: np.ndarray, closed: bool) -> np.ndarray:
    """Median then moving mean along the curve, per channel (wrapping if closed)."""
    n = len(values)
    mode = "wrap" if closed else "nearest"
    out = values
    med = min(COLOR_MEDIAN_WINDOW, n if n % 2 else n - 1)
    if med >= 3:
        out = ndi.median_filter(out, size=(med, 1), mode=mode)
    mean = min(COLOR_MEAN_WINDOW, n if n % 2 else n - 1)
    if mean >= 3:
        out = ndi.uniform_filter1d(out, mean, axis=0, mode=mode)
    return out


def side_colors(image, polyline, closed=None, gradient=None, reach=None, gradient_scale=None):
    """Boundary colours on both sides of a curve, sampled where the paper says.

    Along the left normal ``(dy, −dx)`` and its opposite, offsets from
    :data:`SIDE_NEAREST` to ``reach`` pixels are probed; each side takes the
    colour at the offset of the *largest gradient difference* to the edge,
    i.e. where the colour gradient has fallen the most (the flattest probe,
    nearer probes winning ties).  The samples are then filtered robustly
    along the curve: a running median (outliers such as a hair crossing the
    edge) and a running mean.

    Parameters
    ----------
    image : (H, W, 3) float array
        RGB in [0, 1] (``I_rh``).
    polyline : (N, 2) array_like
        Vertices ``(x, y)``, preferably dense (about one per pixel).
    closed : bool, optional
        Whether the curve is a loop; default: last vertex equals the first.
    gradient : (H, W) float array, optional
        Precomputed :func:`gradient_magnitude` of ``image``.
    reach : float, optional
        Farthest probe in pixels; default :data:`SIDE_REACH_FRACTION` of the
        diagonal (at least :data:`SIDE_MIN_REACH`).
    gradient_scale : float, optional
        Typical gradient (the median of ``gradient``), which scales the
        preference for near probes; computed when not given.

    Returns
    -------
    left, right : (N, 3) float64
        RGB in [0, 1] per vertex.
    """
    img = np.ascontiguousarray(image, dtype=np.float32)
    pts = np.asarray(polyline, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise InputError(f"polyline must be N×2 (x, y) with N ≥ 2, got shape {pts.shape}")
    if closed is None:
        closed = len(pts) > 2 and bool(np.all(pts[0] == pts[-1]))
    if gradient is None:
        gradient = gradient_magnitude(img)
    if reach is None:
        reach = max(SIDE_MIN_REACH, SIDE_REACH_FRACTION * math.hypot(*img.shape[:2]))
    if gradient_scale is None:
        gradient_scale = float(np.median(gradient))
    return _side_colors_batch(img, gradient, [(pts, bool(closed))], reach, gradient_scale)[0]


def _core(pts: np.ndarray, closed: bool) -> np.ndarray:
    """A closed polyline without its repeated last vertex."""
    if closed and len(pts) > 2 and np.all(pts[0] == pts[-1]):
        return pts[:-1]
    return pts


def _side_colors_batch(img, gradient, curves, reach, gradient_scale):
    """:func:`side_colors` of many curves with one sampling call per side."""
    if not curves:
        return []
    offsets = np.arange(SIDE_NEAREST, reach + 1e-9, SIDE_STEP)
    cores = [_core(p, c) for p, c in curves]
    flags = [c for _, c in curves]
    allp, alln = np.vstack(cores), _batch_normals(cores, flags)   # normals (dy, −dx)
    m = len(allp)
    penalty = SIDE_DISTANCE_PENALTY * (gradient_scale + 1e-4) * offsets[None, :]
    sides = []
    for sign in (1.0, -1.0):
        probes = allp[:, None, :] + sign * offsets[None, :, None] * alln[:, None, :]
        g = _sample(gradient, probes.reshape(-1, 2)).reshape(m, len(offsets))
        best = np.argmin(g + penalty, axis=1)
        sides.append(_sample(img, probes[np.arange(m), best]).astype(np.float64))
    lengths = [len(core) for core in cores]
    both = np.clip(_filter_along_batch(np.hstack(sides), lengths, flags), 0.0, 1.0)
    out = []
    start = 0
    for core, (pts, closed) in zip(cores, curves):
        stop = start + len(core)
        c = both[start:stop]
        if len(core) < len(pts):
            c = np.vstack([c, c[:1]])
        out.append((c[:, :3], c[:, 3:]))
        start = stop
    return out


# ------------------------------------------------------------- extraction
def _runs(flags: np.ndarray, min_run: int, closed: bool):
    """Split a boolean sequence into runs, merging runs shorter than ``min_run``."""
    n = len(flags)
    f = flags.copy()
    for _ in range(3):  # merging can create new short runs; a few passes settle it
        change = np.nonzero(f[1:] != f[:-1])[0] + 1
        bounds = np.concatenate([[0], change, [n]])
        lengths = np.diff(bounds)
        short = np.nonzero(lengths < min_run)[0]
        if len(short) == 0 or len(lengths) == 1:
            break
        for r in short:
            a, b = bounds[r], bounds[r + 1]
            f[a:b] = ~f[a]
    change = np.nonzero(f[1:] != f[:-1])[0] + 1
    bounds = np.concatenate([[0], change, [n]])
    runs = [(int(bounds[i]), int(bounds[i + 1]), bool(f[bounds[i]])) for i in range(len(bounds) - 1)]
    if closed and len(runs) > 1 and runs[0][2] == runs[-1][2]:
        # the loop's first and last runs are one run across the seam
        a0, b0, v = runs.pop(0)
        a1, b1, _ = runs.pop()
        runs.append((a1, b0 + n, v))
    return runs


def extract_curves(image_rh, edges, dc_mask, labels, *, min_length=None,
                   length_budget=LENGTH_BUDGET, tolerance=GEOMETRY_TOLERANCE,
                   color_tolerance=COLOR_TOLERANCE):
    """Diffusion curves of a portrait from its probability edges and DC mask.

    Parameters
    ----------
    image_rh : (H, W, 3) float array
        ``I_rh``, RGB in [0, 1]: the boundary colours come from it.
    edges : EdgeMap
        :func:`~.edges.probability_edges` of ``image_rh``.
    dc_mask : (H, W) float array or None
        ``I_m`` (:func:`~.dcmask.dc_mask`); None marks every curve in-mask.
    labels : (H, W) int array or None
        CelebAMask-HQ label ids (e.g. :func:`~.parsing.parse_face`); None
        labels every curve ``"skin"``.
    min_length : float, optional
        Shortest kept curve, pixels (default :func:`default_min_length`).
    length_budget : float
        Largest total curve length as a fraction of the pixel count; the
        weakest curves go first when the edges exceed it.
    tolerance, color_tolerance : float
        Simplification tolerances (:func:`simplify`).

    Returns
    -------
    list of CurveSpec
        Strongest first.
    """
    img = np.asarray(image_rh)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image_rh must be H×W×3, got shape {img.shape}")
    img = np.ascontiguousarray(img, dtype=np.float32)
    h, w = img.shape[:2]
    if edges.thin.shape != (h, w):
        raise InputError(f"edge map is {edges.thin.shape}, image_rh is {(h, w)}")
    if min_length is None:
        min_length = default_min_length((h, w))
    if dc_mask is not None:
        m = np.asarray(dc_mask, np.float32)
        if m.shape != (h, w):
            raise InputError(f"dc_mask is {m.shape}, image_rh is {(h, w)}")
        k = 2 * MASK_REACH + 1
        near_mask = cv2.dilate((m > MASK_LEVEL).astype(np.uint8),
                               cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) > 0
    else:
        near_mask = None
    lab = None
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (h, w):
            raise InputError(f"labels are {lab.shape}, image_rh is {(h, w)}")
    strength = np.asarray(edges.strength, np.float32)
    face = face_saliency(lab, min_length) if lab is not None else None
    face_min = face.min_length if face is not None else min_length

    # 1. chains → pieces of uniform mask membership
    # (each piece's length is computed once, by chain_length, and reused;
    # chains that touch the face may be as short as its features)
    pieces, piece_length, piece_min = [], [], []
    for rc, closed in trace_chains(edges.thin):
        xy = rc[:, ::-1].astype(np.float64)
        length = chain_length(xy, closed)
        if length < face_min:
            continue
        local_min = min_length
        if face is not None and face_min < min_length and face.near[rc[:, 0], rc[:, 1]].any():
            local_min = face_min
        if length < local_min:
            continue
        flags = (near_mask[rc[:, 0], rc[:, 1]] if near_mask is not None
                 else np.ones(len(rc), bool))
        s = strength[rc[:, 0], rc[:, 1]]
        if flags.all() or not flags.any():   # one run (what _runs returns)
            runs = [(0, len(flags), bool(flags[0]))]
        else:
            runs = _runs(flags, MASK_MIN_RUN, closed)
        if len(runs) == 1:
            pieces.append((xy, closed, runs[0][2], float(s.mean())))
            piece_length.append(length)
            piece_min.append(local_min)
            continue
        n = len(xy)
        for a, b, inside in runs:
            idx = np.arange(a, b + 1) % n if closed else np.arange(a, min(b + 1, n))
            part = xy[idx]
            length = chain_length(part)
            if length >= local_min:
                pieces.append((part, False, inside, float(s[idx].mean())))
                piece_length.append(length)
                piece_min.append(local_min)

    # 2. budget: the most salient first (strength, then length: short
    #    pieces are clutter more often than features), the person before
    #    its background.  Then the face's allowance: the face's curves left
    #    out (its features are short and faint next to a flag or a suit)
    #    ranked by their face weight (features inside it first, then the
    #    face and hair contours around it) fill FACE_EXTRA_BUDGET more.
    dense_all = [(np.vstack([xy, xy[:1]]) if closed else xy, closed) for xy, closed, _, _ in pieces]
    labelled = (_curve_labels(lab, dense_all) if lab is not None
                else [("skin", (None, None))] * len(pieces))
    names_all = [name for name, _ in labelled]
    base_score = np.array([_salience(p, min_length, length)
                           * (PORTRAIT_BOOST if n != "background" else 1.0)
                           * (MASK_BOOST if p[2] else 1.0)
                           for p, n, length in zip(pieces, names_all, piece_length)])
    piece_length = np.asarray(piece_length, np.float64)
    budget = length_budget * h * w
    taken = np.zeros(len(pieces), bool)
    # the plain ranking sees only curves of the global minimum length, so
    # everything it keeps is what it keeps without a face
    order = np.argsort(-base_score, kind="stable")
    used = 0.0
    for i in order:
        if piece_length[i] < min_length or used + piece_length[i] > budget:
            continue
        used += piece_length[i]
        taken[i] = True
    if face is not None and len(pieces):
        face_w = face.weights([p[0] for p in pieces])
        feature = np.array([FEATURE_BOOST if n in FEATURE_NAMES else 1.0 for n in names_all])
        face_score = np.array([_salience(p, m, length) * (MASK_BOOST if p[2] else 1.0)
                               for p, m, length in zip(pieces, piece_min, piece_length)])
        face_score *= face_w * feature
        extra = FACE_EXTRA_BUDGET * budget
        for i in np.argsort(-face_score, kind="stable"):
            if taken[i] or face_w[i] <= 1.0 + 1e-6:
                continue
            if piece_length[i] > extra:
                continue
            extra -= piece_length[i]
            taken[i] = True
    kept = [pieces[i] for i in order if taken[i]]
    names = [labelled[i] for i in order if taken[i]]

    # 3. colours, simplification, labels (batched over all curves)
    grad = gradient_magnitude(img)
    grad_scale = float(np.median(grad[::4, ::4]))
    reach = max(SIDE_MIN_REACH, SIDE_REACH_FRACTION * math.hypot(h, w))
    dense = [(np.vstack([xy, xy[:1]]) if closed else xy, closed) for xy, closed, _, _ in kept]
    colours = _side_colors_batch(img, grad, dense, reach, grad_scale)
    keeps = _simplify_batch([(d, np.hstack(c)) for (d, _), c in zip(dense, colours)],
                            tolerance, color_tolerance)
    specs = []
    for (d, _), (left, right), keep, (name, sides), piece in zip(dense, colours, keeps, names, kept):
        specs.append(CurveSpec(d[keep], left[keep], right[keep], name, bool(piece[2]), piece[3],
                               sides))
    return specs


def _salience(piece, min_length, length=None) -> float:
    xy, closed, _, strength = piece
    if length is None:
        length = chain_length(xy, closed)
    return math.sqrt(strength) * math.sqrt(min(1.0, length / (SALIENT_LENGTH * min_length)))


#: Curves shorter than this many minimum lengths rank lower in the budget.
SALIENT_LENGTH = 4.0
#: Face saliency (:func:`face_saliency`): ranking boosts of curves inside the
#: face (its features) and of curves near it (face and hair contours), as a
#: weight averaged along the curve.
FACE_INTERIOR_BOOST = 3.0
#: The face's allowance on top of the length budget, as a fraction of it:
#: only curves near the face may use it (DC pixels stay under 5 %).
FACE_EXTRA_BUDGET = 0.1
FACE_NEAR_BOOST = 2.0
#: The face's interior is the face eroded by this fraction of its size
#: (√area); "near" is the face dilated by FACE_NEAR_FRACTION of it.
FACE_INSET_FRACTION = 0.04
FACE_NEAR_FRACTION = 0.12
#: Shortest kept curve touching the face: this fraction of the face size,
#: at least FACE_MIN_LENGTH_PX (and never above the global minimum length).
FACE_MIN_LENGTH_FRACTION = 0.05
FACE_MIN_LENGTH_PX = 4.0
#: Curve labels of facial features (from a full parsing map) and their boost.
FEATURE_NAMES = frozenset({"eye", "brow", "lip", "mouth", "nose"})
FEATURE_BOOST = 1.5
#: CelebAMask-HQ ids that make up the face (skin, nose, glasses, eyes, brows,
#: mouth, lips); the coarse parser's skin blob also holds the neck.
FACE_IDS = (1, 2, 3, 4, 5, 6, 7, 10, 11, 12)
#: Face components smaller than this fraction of the largest one are ignored.
FACE_COMPONENT_FRACTION = 0.25
#: Longer side of the grid the face's shape is worked out on.
FACE_WORK_SIDE = 256


@dataclass
class FaceSaliency:
    """Where the face is, for ranking curves (see :func:`face_saliency`).

    Attributes
    ----------
    weight : (H, W) float32
        FACE_INTERIOR_BOOST inside the face, FACE_NEAR_BOOST around it, 1 elsewhere.
    near : (H, W) bool
        The face dilated (weight > 1).
    box : (x0, y0, x1, y1)
        Bounding box of the face (undilated), pixels.
    size : float
        √area of the face, pixels.
    min_length : float
        Shortest kept curve near the face.
    """

    weight: np.ndarray
    near: np.ndarray
    box: tuple
    size: float
    min_length: float

    def weights(self, polylines) -> np.ndarray:
        """Mean weight along each (x, y) polyline."""
        if not polylines:
            return np.ones(0)
        h, w = self.weight.shape
        lengths = np.fromiter((len(p) for p in polylines), np.int64, len(polylines))
        xy = np.rint(np.vstack(polylines)).astype(np.int64)
        vals = self.weight[np.clip(xy[:, 1], 0, h - 1), np.clip(xy[:, 0], 0, w - 1)]
        cid = np.repeat(np.arange(len(polylines)), lengths)
        return np.bincount(cid, weights=vals, minlength=len(polylines)) / np.maximum(lengths, 1)


def face_saliency(labels, min_length=None):
    """The face of a label map and a ranking weight that favours it.

    The face is the union of the :data:`FACE_IDS` components at least
    :data:`FACE_COMPONENT_FRACTION` of the largest one, holes filled (eyes
    and mouth of a coarse parse are holes of the skin).  Its size is √area,
    whatever the portrait's framing, so a small face (the astronaut's) gets
    a minimum curve length that fits its features and a CelebA-HQ close-up
    one near the global minimum.

    Returns
    -------
    FaceSaliency or None
        None when the labels hold no face.
    """
    lab = np.asarray(labels)
    h, w = lab.shape
    face = np.isin(lab, FACE_IDS).astype(np.uint8)
    if not face.any():
        return None
    # the shape work runs on a coarse grid (the face is large and smooth)
    factor = min(1.0, FACE_WORK_SIDE / max(h, w))
    wh, ww = max(1, round(h * factor)), max(1, round(w * factor))
    small = (cv2.resize(face, (ww, wh), interpolation=cv2.INTER_AREA) if factor < 1
             else face)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + np.flatnonzero(areas >= FACE_COMPONENT_FRACTION * areas.max())
    small = np.isin(comp, keep).astype(np.uint8)
    # fill holes: the background is what a flood from outside reaches
    pad = np.pad(1 - small, 1, constant_values=1)
    ff = np.zeros((wh + 4, ww + 4), np.uint8)
    cv2.floodFill(pad, ff, (0, 0), 2)
    small = (pad[1:-1, 1:-1] != 2).astype(np.uint8)
    sx, sy = w / ww, h / wh
    area = float(small.sum()) * sx * sy
    if area < 16:
        return None
    size = math.sqrt(area)
    scale = math.sqrt(sx * sy)
    inset = max(1.0, FACE_INSET_FRACTION * size / scale)
    reach = max(2.0, FACE_NEAR_FRACTION * size / scale)
    inside = cv2.distanceTransform(small, cv2.DIST_L2, 3)
    outside = cv2.distanceTransform(1 - small, cv2.DIST_L2, 3)
    weight = np.ones((wh, ww), np.float32)
    weight[outside <= reach] = FACE_NEAR_BOOST
    weight[inside > inset] = FACE_INTERIOR_BOOST
    if factor < 1:
        weight = cv2.resize(weight, (w, h), interpolation=cv2.INTER_NEAREST)
    near = weight > 1.0
    ys, xs = np.nonzero(small)
    box = (int(xs.min() * sx), int(ys.min() * sy),
           int(math.ceil((xs.max() + 1) * sx)), int(math.ceil((ys.max() + 1) * sy)))
    if min_length is None:
        min_length = default_min_length((h, w))
    face_min = min(min_length, max(FACE_MIN_LENGTH_PX, FACE_MIN_LENGTH_FRACTION * size))
    return FaceSaliency(weight, near, box, size, face_min)
#: Ranking boosts: curves on the person (label not background) and curves
#: in the DC mask (material features) go before background clutter.
PORTRAIT_BOOST = 1.5
MASK_BOOST = 1.25
#: Curve label of each (side, side) pair of CelebAMask-HQ ids, ids < 32.
_PAIR_NAME = None


def _curve_labels(lab: np.ndarray, curves) -> list:
    """Per curve, the most frequent per-point label (a point names the part it
    bounds) and the most frequent part on each side: ``(label, (left, right))``."""
    global _PAIR_NAME
    if _PAIR_NAME is None:
        names = list(dict.fromkeys(CURVE_LABEL_PRIORITY))
        table = np.zeros((32, 32), np.int64)
        for i in range(32):
            for j in range(32):
                table[i, j] = names.index(curve_label((i, j)))
        _PAIR_NAME = (table, names)
    table, names = _PAIR_NAME
    h, w = lab.shape
    if not curves:
        return []
    cores = [_core(d, c) for d, c in curves]
    allp = np.vstack(cores)
    normal = _batch_normals(cores, [c for _, c in curves])
    side = []
    for sign in (1.0, -1.0):
        q = np.rint(allp + sign * LABEL_OFFSET * normal).astype(np.int64)
        side.append(np.clip(lab[np.clip(q[:, 1], 0, h - 1), np.clip(q[:, 0], 0, w - 1)], 0, 31))
    lengths = np.fromiter((len(c) for c in cores), np.int64, len(cores))
    cid = np.repeat(np.arange(len(cores)), lengths)

    def majority(ids):
        # votes per (curve, name); the most frequent name, the first on ties
        votes = np.bincount(cid * len(names) + ids, minlength=len(cores) * len(names))
        return [names[int(i)] for i in np.argmax(votes.reshape(len(cores), len(names)), axis=1)]

    # the part of one side alone: the pair (id, id)
    both, left, right = majority(table[side[0], side[1]]), majority(table[side[0], side[0]]), \
        majority(table[side[1], side[1]])
    return [(b, (l, r)) for b, l, r in zip(both, left, right)]


def anchor_curve(image_rh) -> CurveSpec:
    """A curve along the top row, for images in which no edge qualifies.

    A PVG needs Dirichlet pixels (without any, Δu = f fixes u only up to a
    constant).  Its left side falls outside the image; its right side, one
    row down, takes the row's colours at the two ends (the top-level
    fields' offsets make the render exact there).
    """
    img = np.asarray(image_rh, dtype=np.float64)
    h, w = img.shape[:2]
    row = min(1, h - 1)
    points = np.array([[0.0, 0.0], [w - 1.0, 0.0]])
    right = np.clip(img[row, [0, w - 1]], 0, 1)
    return CurveSpec(points, right.copy(), right, "background", False, 0.0,
                     ("background", "background"))


def add_curves(pvg, specs):
    """Add :class:`CurveSpec` curves to a PVG's base level; returns the new curves."""
    out = []
    for spec in specs:
        out.append(pvg.add_curve(spec.points, np.clip(spec.left, 0, 1), np.clip(spec.right, 0, 1),
                                 label=spec.label, in_mask=spec.in_mask,
                                 side_labels=spec.side_labels))
    return out
