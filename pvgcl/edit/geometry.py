"""Moving every primitive of a PVG through one map of the plane.

:func:`remap_pvg` is the machinery behind :func:`pvgcl.edit.deform` and
:func:`transform`: curves and region polygons move through the point map
(subdivided where the map bends them), and the top level is regenerated on
the moved geometry from what the fields encode (:mod:`pvgcl.regrid`), warped
by the inverse map.  Base + top of the result renders the input's render
warped: no flap, seam or ghost where a curve moved.
"""
from __future__ import annotations

import copy

import numpy as np

from ..errors import InputError
from ..model import HierarchicalPVG
from ..primitive import freeze
from ..regrid import Remap, field_sources, regrid_field

#: A segment whose mapped midpoint is farther than this (pixels) from the
#: midpoint of its mapped ends is split in two ...
BEND_TOLERANCE = 0.1
#: ... at most this many times over.
MAX_SPLITS = 6
#: Options for the fine-detail field under a change of geometry.
FINE_OPTIONS = ("warp", "drop")


def remap_pvg(pvg, map_points, grid, *, fine="warp", length_scale=1.0,
              mirror=False) -> HierarchicalPVG:
    """A new PVG with every primitive of ``pvg`` moved (the input is untouched).

    Parameters
    ----------
    pvg : HierarchicalPVG
    map_points : callable
        (N, 2) points of ``pvg`` → (N, 2) points of the result.
    grid : pvgcl.regrid.Remap or None
        The same map as a warp of images onto the result's grid (its shape
        is the result's ``(height, width)``); None for the identity, whose
        fields are copied as they are.
    fine : {"warp", "drop"}
        The fine-detail field (fPR) follows the map, or is dropped.
    length_scale : float
        How the map scales lengths (region shrink distances δ follow it).
    mirror : bool
        The map reverses orientation: curve sides swap (left is the side of
        the normal ``(dy, −dx)``, which a reflection turns over).

    Returns
    -------
    HierarchicalPVG
    """
    if fine not in FINE_OPTIONS:
        raise InputError(f"fine must be one of {', '.join(map(repr, FINE_OPTIONS))}, got {fine!r}")
    h, w = pvg.shape if grid is None else grid.shape
    out = HierarchicalPVG(width=w, height=h)
    _move_curves(pvg, out, map_points, mirror)
    _move_regions(pvg, out, map_points, length_scale)
    if grid is None:
        for name, f in pvg.fields.items():
            if fine == "warp" or name != "fine":
                out.set_field(name, f.laplacian, boundary=f.boundary, enabled=f.enabled,
                              coefficient=f.coefficient, potential=f.potential)
    else:
        _regenerate_fields(pvg, out, grid, keep_fine=fine == "warp")
    out.metadata = copy.deepcopy(pvg.metadata)
    return out


def subdivided(polylines, map_points, width=0):
    """Map polylines, splitting the segments the map bends (all in one batch).

    Parameters
    ----------
    polylines : list of (points, attributes, closed)
        ``points`` (N, 2); ``attributes`` (N, width) per-vertex values (the
        curves' colours) interpolated linearly at new vertices, as the
        rasterizer interpolates them along a segment, or None; ``closed``:
        the last vertex repeats the first and stays its exact copy.
    map_points : callable
    width : int
        Columns of the attributes.

    Returns
    -------
    list of (moved (M, 2), attributes (M, width))
    """
    if not polylines:
        return []
    counts = [len(p) for p, _, _ in polylines]
    pts = np.vstack([np.asarray(p, dtype=np.float64) for p, _, _ in polylines])
    attrs = np.vstack([np.zeros((n, width)) if a is None else np.asarray(a, np.float64)
                       for (_, a, _), n in zip(polylines, counts)])
    pid = np.repeat(np.arange(len(polylines)), counts)
    moved = map_points(pts)
    for _ in range(MAX_SPLITS):
        seg = np.flatnonzero(pid[:-1] == pid[1:])
        mid = 0.5 * (pts[seg] + pts[seg + 1])
        moved_mid = map_points(mid)
        bend = np.hypot(*(moved_mid - 0.5 * (moved[seg] + moved[seg + 1])).T)
        split = bend > BEND_TOLERANCE
        if not split.any():
            break
        at = seg[split] + 1
        pts = np.insert(pts, at, mid[split], axis=0)
        moved = np.insert(moved, at, moved_mid[split], axis=0)
        attrs = np.insert(attrs, at, 0.5 * (attrs[at - 1] + attrs[at]), axis=0)
        pid = np.insert(pid, at, pid[at])
    ends = np.cumsum(np.bincount(pid, minlength=len(polylines)))
    out = []
    for (_, _, closed), start, end in zip(polylines, np.r_[0, ends[:-1]], ends):
        m = moved[start:end].copy()
        if closed:
            m[-1] = m[0]
        out.append((m, attrs[start:end]))
    return out


def _move_curves(pvg, out, map_points, mirror):
    curves = pvg.curves
    moved = subdivided([(c.points, np.hstack([c.left, c.right]), c.closed) for c in curves],
                       map_points, width=6)
    for c, (pts, colours) in zip(curves, moved):
        left, right = np.clip(colours[:, :3], 0, 1), np.clip(colours[:, 3:], 0, 1)
        sides = c.side_labels
        if mirror:
            left, right, sides = right, left, sides[::-1]
        out.add_curve(pts, left, right, label=c.label, in_mask=c.in_mask, side_labels=sides)


def _move_regions(pvg, out, map_points, length_scale):
    polygons = []           # every outline of every region (and its origin), in order
    for r in pvg.regions:
        polygons += [r.polygon, *r.holes]
        if r.origin is not None:
            polygons += [r.origin["polygon"], *r.origin["holes"]]
    moved = iter(m[:-1] for m, _ in subdivided(
        [(np.vstack([p, p[:1]]), None, True) for p in polygons], map_points))

    def scaled(length):
        return None if length is None else length * length_scale

    for r in pvg.regions:
        polygon, holes = next(moved), [next(moved) for _ in r.holes]
        origin = None
        if r.origin is not None:
            o = dict(r.origin)
            o["polygon"], o["holes"] = next(moved), [next(moved) for _ in o["holes"]]
            for key in ("delta", "feather"):
                if key in o:
                    o[key] = scaled(o[key])
            origin = o
        if r.profile == "mesa":
            strength = {"laplacian": r.laplacian, "delta": scaled(r.delta_as_given)}
        else:
            strength = {"amplitude": r.amplitude, "feather": scaled(r.feather_as_given)}
        out.add_region(polygon, kind=r.kind, blend=r.blend, opacity=r.opacity, holes=holes,
                       label=r.label, origin=origin, profile=r.profile, **strength)


def _regenerate_fields(pvg, out, grid, keep_fine):
    from ..rasterize import rasterize_base
    from ..vectorization.fields import nearest_fill

    names = [n for n in pvg.fields if keep_fine or n != "fine"]
    if not names:
        return
    sources = field_sources(pvg, names)
    base = rasterize_base(out, 1.0, sides=True)
    for name in names:
        field = pvg.fields[name]
        laplacian, boundary, potential = regrid_field(sources[name], grid, base,
                                                      with_potential=True)
        if boundary is not None and sources[name].relative:
            # relative offsets are defined on the curve pixels: extend them
            # as the vectorizer does, so small later curve moves keep them
            boundary = nearest_fill(boundary, base[0])
        freeze(laplacian, boundary, potential)      # fresh arrays: kept without copies
        out.set_field(name, laplacian, boundary=boundary, enabled=field.enabled,
                      coefficient=field.coefficient, potential=potential)


def transform(pvg, matrix, shape=None, *, fine="warp") -> HierarchicalPVG:
    """Apply an affine map to a PVG: rotate, scale, shear, translate, crop.

    Parameters
    ----------
    pvg : HierarchicalPVG
    matrix : (2, 3) or (3, 3) array_like
        Maps a point ``(x, y)`` of ``pvg`` to ``matrix @ (x, y, 1)`` of the
        result (the convention of ``cv2.warpAffine`` and
        ``cv2.getRotationMatrix2D``).
    shape : (height, width), optional
        The result's grid (default: the input's).  A crop window
        ``(x0, y0, w, h)`` is ``matrix = [[1, 0, −x0], [0, 1, −y0]]``,
        ``shape = (h, w)``.
    fine : {"warp", "drop"}

    Returns
    -------
    HierarchicalPVG
        Base + top renders the input's render warped by the map
        (``cv2.warpAffine`` with bicubic interpolation, the border replicated).
    """
    from ..model import check_size

    a = _affine(matrix)
    linear, shift = a[:, :2], a[:, 2]
    det = float(np.linalg.det(linear))
    if not abs(det) > 1e-9:
        raise InputError(f"the affine matrix is singular (determinant {det:.3g})")
    if shape is None:
        shape = pvg.shape
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise InputError(f"shape must be (height, width), got {shape!r}") from None
    w, h = check_size(w, h)
    inv = np.linalg.inv(linear)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    src = np.einsum("ij,jhw->ihw", inv, np.stack([xs - shift[0], ys - shift[1]]))
    grid = Remap(src[0], src[1], laplacian_factor=1.0 / abs(det))
    return remap_pvg(pvg, lambda p: p @ linear.T + shift, grid, fine=fine,
                     length_scale=abs(det) ** 0.5, mirror=det < 0)


def _affine(matrix):
    try:
        m = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("matrix must be a 2×3 or 3×3 affine matrix of numbers") from None
    if m.shape == (3, 3):
        if not np.allclose(m[2], (0, 0, 1)):
            raise InputError(f"a 3×3 matrix must be affine (last row 0, 0, 1), got {m[2].tolist()}")
        m = m[:2]
    if m.shape != (2, 3):
        raise InputError(f"matrix must be a 2×3 or 3×3 affine matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError("matrix contains NaN or infinite values")
    return m
