"""Douglas–Peucker simplification of polylines with colours along them."""
from __future__ import annotations

import numpy as np

from ...channels import channel_max

#: Douglas–Peucker tolerance of the geometry, pixels.
GEOMETRY_TOLERANCE = 0.75
#: Largest error of the linearly interpolated boundary colours between kept
#: vertices (RGB in [0, 1], per channel).
COLOR_TOLERANCE = 0.03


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
            err = np.maximum(err, channel_max(np.abs(c[idx] - interp)) / color_tolerance)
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


def simplify_many(items, tolerance=GEOMETRY_TOLERANCE, color_tolerance=COLOR_TOLERANCE):
    """:func:`simplify` of many polylines in one pass.

    Parameters
    ----------
    items : list of ((N, 2), (N, C)) array pairs
        Points and colours of each polyline.
    tolerance, color_tolerance : float

    Returns
    -------
    list of (K,) int ndarray
        Per polyline, the indices of its kept vertices.
    """
    if not items:
        return []
    lengths = [len(p) for p, _ in items]
    pts = np.vstack([p for p, _ in items])
    cols = np.vstack([c for _, c in items])
    ends = np.cumsum(lengths)
    starts = ends - np.asarray(lengths)
    keep = _simplify_core(pts, cols, tolerance, color_tolerance,
                          np.concatenate([starts, ends - 1]))
    # keep is increasing: each polyline's vertices are one slice of it
    cuts = np.searchsorted(keep, np.append(starts, ends[-1]))
    return [keep[cuts[k]:cuts[k + 1]] - starts[k] for k in range(len(items))]
