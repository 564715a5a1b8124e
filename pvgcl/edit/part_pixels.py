"""The pixels of each semantic part of a PVG, from the PVG alone.

A colour transfer should map the colours a part *shows* (its pixels), not
the colours its curves carry: curve colours sit on edges, and weighting them
by curve length over-counts outlines and under-counts the broad areas
between them.  A PVG has no label map, but every curve side carries its
part, and the parts are bounded by curves, so each pixel belongs to the part
of the nearest curve side: :func:`part_map` is the Voronoi partition of
points set just beside every curve, on each side, labelled by that side.
:func:`part_pixels` renders the PVG (all levels, so the pixels are the
photo's) at a small working size and groups the pixels by that map.
"""
from __future__ import annotations

import numpy as np

from ..render_grid import scaled_shape, to_render_coords
from ..vectorization.fields import nearest_fill

#: Long side (px) of the render the part pixels come from: enough pixels for
#: a few hundred colour cells, and a render of a few tens of milliseconds.
WORK_SIZE = 256
#: Distance (px of the working grid) from a curve to the points that carry
#: its sides' labels.
SIDE_OFFSET = 1.5


def work_scale(pvg) -> float:
    """Scale of the working grid: long side :data:`WORK_SIZE`, never above 1."""
    return min(1.0, WORK_SIZE / max(pvg.width, pvg.height))


def side_samples(pvg, scale: float) -> tuple:
    """Points beside every curve side that has a label, about one per pixel.

    Parameters
    ----------
    pvg : HierarchicalPVG
    scale : float
        Grid of the points relative to the PVG's (a point ``p`` maps to
        ``(p + 0.5)·scale − 0.5``, as the renderer's).

    Returns
    -------
    points : (K, 2) float64 ndarray
        ``(x, y)`` on the scaled grid, :data:`SIDE_OFFSET` from each
        segment along its left normal ``(dy, −dx)`` for the left side,
        against it for the right.
    codes : (K,) int64 ndarray
        Index of the side's part in ``names``.
    names : list of str
        The parts, sorted.
    """
    curves = pvg.curves
    names = sorted({label for c in curves for label in c.side_labels if label is not None})
    if not curves or not names:
        return np.zeros((0, 2)), np.zeros(0, np.int64), names
    index = {name: k for k, name in enumerate(names)}
    side_codes = np.array([[-1 if label is None else index[label] for label in c.side_labels]
                           for c in curves], np.int64)
    path = to_render_coords(np.concatenate([c.points for c in curves]), scale)
    owner = np.repeat(np.arange(len(curves)), [len(c.points) for c in curves])
    joined = owner[:-1] == owner[1:]          # consecutive vertices of one curve
    start, step, owner = path[:-1][joined], np.diff(path, axis=0)[joined], owner[:-1][joined]
    length = np.hypot(step[:, 0], step[:, 1])
    real = length > 0
    start, step, owner, length = start[real], step[real], owner[real], length[real]
    count = np.ceil(length).astype(np.int64)
    segment = np.repeat(np.arange(len(count)), count)
    at = (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)) / count[segment]
    dense = start[segment] + at[:, None] * step[segment]
    normal = np.stack([step[:, 1], -step[:, 0]], axis=1)[segment] / length[segment, None]
    points = np.concatenate([dense + SIDE_OFFSET * normal, dense - SIDE_OFFSET * normal])
    codes = np.concatenate([side_codes[owner[segment], 0], side_codes[owner[segment], 1]])
    labelled = codes >= 0
    return points[labelled], codes[labelled], names


def part_map(pvg, scale: float) -> tuple:
    """Each pixel's part on the scaled grid: that of the nearest side point.

    Returns
    -------
    codes : (H', W') int32 ndarray
        Index into ``names`` per pixel; −1 everywhere when no curve side
        has a label.
    names : list of str
        The parts, sorted.
    """
    height, width = scaled_shape(pvg, scale)
    points, side_codes, names = side_samples(pvg, scale)
    codes = np.full((height, width), -1, np.int32)
    xy = np.rint(points).astype(np.int64)
    inside = (xy[:, 0] >= 0) & (xy[:, 0] < width) & (xy[:, 1] >= 0) & (xy[:, 1] < height)
    if not inside.any():
        return codes, names
    codes[xy[inside, 1], xy[inside, 0]] = side_codes[inside]
    seeded = codes >= 0
    nearest = nearest_fill(codes[:, :, None].astype(np.float32), seeded)
    return nearest[:, :, 0].astype(np.int32), names


def part_pixels(pvg, device=None) -> dict:
    """``part → (N, 3)`` sRGB pixels of the PVG's render at the working size.

    Parameters
    ----------
    pvg : HierarchicalPVG
    device : optional
        Device for the render (see :func:`pvgcl.device.get_context`).
    """
    from ..renderer import render

    scale = work_scale(pvg)
    codes, names = part_map(pvg, scale)
    if not names:
        return {}
    image = np.clip(render(pvg, scale=scale, device=device), 0.0, 1.0)
    return {name: image[codes == k].astype(np.float64) for k, name in enumerate(names)}
