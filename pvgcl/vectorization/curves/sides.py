"""Boundary colours on both sides of curves (paper §4), and curve normals.

Along each curve point's left normal ``(dy, −dx)`` and its opposite, offsets
from :data:`SIDE_NEAREST` to a reach are probed; each side takes the colour
at the flattest probe, and the samples are filtered robustly along the curve.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from ...errors import InputError
from ...strips import by_strips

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
#: cv2.remap maps must stay below 32767 per side: sample in rows of this many.
REMAP_COLS = 4096


def side_reach(shape) -> float:
    """Farthest side-colour probe for an image of ``shape`` (H, W), pixels."""
    return max(SIDE_MIN_REACH, SIDE_REACH_FRACTION * math.hypot(shape[0], shape[1]))


def open_polyline(pts: np.ndarray, closed: bool) -> np.ndarray:
    """A closed polyline without its repeated last vertex (others unchanged)."""
    if closed and len(pts) > 2 and np.all(pts[0] == pts[-1]):
        return pts[:-1]
    return pts


def left_normals(cores, closed_flags) -> np.ndarray:
    """Left normals ``(dy, −dx)`` for many dense polylines at once.

    Unit tangents from the points TANGENT_SPAN either side (wrapping round on
    closed polylines, clamped at open ends); ``cores`` are the polylines
    without a repeated closing vertex (:func:`open_polyline`).

    Returns
    -------
    (M, 2) float64
        The normals of all points, concatenated in order.
    """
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

def _filter_along(values: np.ndarray, lengths, closed_flags) -> np.ndarray:
    """Median then moving mean along each curve, per channel.

    ``values`` holds the curves' samples concatenated; windows wrap round on
    closed curves and clamp ("nearest") on open ones, as the scipy filters
    with those modes.  A curve shorter than a window uses the largest odd
    window that fits it (none below 3).
    """
    lengths = np.asarray(lengths, np.int64)
    closed_flags = np.asarray(closed_flags, bool)
    starts = np.cumsum(lengths) - lengths
    odd = np.where(lengths % 2 == 1, lengths, lengths - 1)
    med = np.minimum(COLOR_MEDIAN_WINDOW, odd)
    mean = np.minimum(COLOR_MEAN_WINDOW, odd)
    out = np.empty_like(values)
    for med_w, mean_w in set(zip(med.tolist(), mean.tolist())):
        group = np.flatnonzero((med == med_w) & (mean == mean_w))
        sel = np.concatenate([np.arange(starts[j], starts[j] + lengths[j]) for j in group])
        v = values[sel]
        lg, cg = lengths[group], closed_flags[group]
        if med_w >= 3:
            v = _window_median(v[_window_index(lg, cg, med_w).T])
        if mean_w >= 3:
            v = v[_window_index(lg, cg, mean_w).T].mean(axis=0)
        out[sel] = v
    return out


#: Devillard's median-of-9 selection network ("Fast median search", 1998):
#: 19 compare-exchanges after which position 4 holds the median.
MEDIAN9_NETWORK = ((1, 2), (4, 5), (7, 8), (0, 1), (3, 4), (6, 7), (1, 2), (4, 5), (7, 8),
                   (0, 3), (5, 8), (4, 7), (3, 6), (1, 4), (2, 5), (4, 7), (4, 2), (6, 4),
                   (4, 2))


def _window_median(windows: np.ndarray) -> np.ndarray:
    """The median of ``windows`` (k, M, C), k odd, over its first axis.

    Windows of 9 (all but the shortest curves') go through
    :data:`MEDIAN9_NETWORK`, elementwise on whole (M, C) planes, a third of
    the time of a sort along the window; the median is one of the window's
    values either way."""
    if len(windows) != 9:
        return np.sort(windows, axis=0)[len(windows) // 2]
    planes = list(windows)
    for a, b in MEDIAN9_NETWORK:
        planes[a], planes[b] = np.minimum(planes[a], planes[b]), np.maximum(planes[a], planes[b])
    return planes[4]


def _sample(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of an H×W(×C) float32 image at (M, 2) points (x, y)."""
    m = len(xy)
    cols = REMAP_COLS
    rows = max(1, -(-m // cols))
    maps = np.zeros((2, rows * cols), np.float32)
    maps[:, :m] = xy.T
    mx = maps[0].reshape(rows, cols)
    my = maps[1].reshape(rows, cols)
    out = cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return out.reshape(rows * cols, -1)[:m] if out.ndim == 3 else out.reshape(-1)[:m]


def gradient_magnitude(image) -> np.ndarray:
    """Colour gradient magnitude ``sqrt(Σ_c |∇I_c|²)`` (Sobel, per pixel), H×W float32.

    Computed on row strips (:func:`pvgcl.strips.by_strips`): the same values,
    a third of the time at a megapixel."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    if img.shape[0] < 3:  # Sobel's reflection needs the whole (tiny) image
        return _gradient_rows(img)
    return by_strips(_gradient_rows, [img], halo=1)


def _gradient_rows(img: np.ndarray) -> np.ndarray:
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    g = cv2.multiply(gx, gx)
    g = cv2.add(g, cv2.multiply(gy, gy))
    if g.ndim == 3:
        g = cv2.transform(g, np.ones((1, g.shape[2]), np.float32))
    return cv2.sqrt(g)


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
        reach = side_reach(img.shape)
    if gradient_scale is None:
        gradient_scale = float(np.median(gradient))
    return side_colors_many(img, gradient, [(pts, bool(closed))], reach, gradient_scale)[0]


def side_colors_many(img, gradient, curves, reach, gradient_scale):
    """:func:`side_colors` of many curves with one sampling call per side.

    Parameters
    ----------
    img : (H, W, 3) float32
        RGB in [0, 1], C-contiguous.
    gradient : (H, W) float32
        :func:`gradient_magnitude` of ``img``.
    curves : list of ((N, 2) float64, bool)
        Dense polylines ``(x, y)`` and whether each is closed.
    reach, gradient_scale : float
        As for :func:`side_colors`.

    Returns
    -------
    list of ((N, 3), (N, 3)) float64
        The left and right colours of each curve's vertices.
    """
    if not curves:
        return []
    offsets = np.arange(SIDE_NEAREST, reach + 1e-9, SIDE_STEP)
    cores = [open_polyline(p, c) for p, c in curves]
    flags = [c for _, c in curves]
    allp, alln = np.vstack(cores), left_normals(cores, flags)   # normals (dy, −dx)
    m = len(allp)
    penalty = SIDE_DISTANCE_PENALTY * (gradient_scale + 1e-4) * offsets[None, :]
    sides = []
    for sign in (1.0, -1.0):
        probes = allp[:, None, :] + sign * offsets[None, :, None] * alln[:, None, :]
        g = _sample(gradient, probes.reshape(-1, 2)).reshape(m, len(offsets))
        best = np.argmin(g + penalty, axis=1)
        sides.append(_sample(img, probes[np.arange(m), best]).astype(np.float64))
    lengths = [len(core) for core in cores]
    both = np.clip(_filter_along(np.hstack(sides), lengths, flags), 0.0, 1.0)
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
