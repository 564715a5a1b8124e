"""Smooth, invertible, local displacement fields from handles.

A handle moves from a source point to a target point.  The displacement
``d(p)`` (the map is ``p ↦ p + d(p)``) is

    d(p) = α(p) · g(p)

- ``g`` is a **thin-plate spline** through the handles' displacements
  (kernel ``r² log r`` plus an affine part; with ``stiffness > 0`` a
  smoothing spline).  Thin-plate splines are the interpolants of least
  bending energy: the smoothest field that moves the handles as asked; they
  reproduce an affine motion (a head tilt sampled by handles) exactly, and
  cost one (K+3)² solve.  Moving least squares would be as smooth but has no
  closed form per pixel (a 2×2 solve per point per evaluation) and moves
  every pixel by its weighted average, so it never fades.
- ``α`` fades ``g`` out: 1 on the convex hull of the sources (the handles'
  spread: there the spline alone decides), falling smoothly (C², quintic) to
  0 at the distance ``radius`` from it, so a mouth edit does not move the
  hair.  The default ``radius`` is the larger of
  :data:`MIN_RADIUS_FRACTION` of the image's smaller side and
  :data:`RADIUS_PER_MOTION` times the largest handle motion (so the fade
  itself cannot fold); pin what must not move with handles that stay put.

The field is evaluated on a lattice of at most :data:`LATTICE_NODES` nodes
(node ``(i, j)`` at pixel ``((j + ½)·step − ½, (i + ½)·step − ½)``) and
interpolated bicubically (OpenCV's kernel, a = −0.75), which is exact for the
integer refinement ``cv2.resize`` does for the dense inverse map; points are
moved with the same kernel in numpy, so curves and fields move identically.
The map is checked for folding (Jacobian determinant > 0 at every node) and
inverted by Newton's method at every node.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError

#: Upper bound on the lattice size the displacement is evaluated on.
LATTICE_NODES = 128 * 128
#: Floors of the default fade radius: a fraction of the image's smaller side ...
MIN_RADIUS_FRACTION = 0.1
#: ... and a multiple of the largest handle motion.
RADIUS_PER_MOTION = 4.0
#: Newton iterations of the inversion, and its tolerance in pixels.
NEWTON_STEPS = 30
NEWTON_TOL = 1e-3
#: Points per block of the spline's evaluation (a block × K float32 matrix).
_CHUNK = 4096
#: Bicubic kernel parameter of OpenCV's INTER_CUBIC.
_CUBIC_A = -0.75


def _cubic_weights(t):
    """OpenCV's bicubic weights of the 4 taps at offsets −1, 0, 1, 2 for fractions ``t``."""
    a = _CUBIC_A
    x = np.stack([1 + t, t, 1 - t, 2 - t])
    near = ((a + 2) * x - (a + 3)) * x * x + 1
    far = ((a * x - 5 * a) * x + 8 * a) * x - 4 * a
    return np.where(x <= 1, near, far)


@dataclass
class Displacement:
    """A displacement field of an image, sampled on a lattice.

    Attributes
    ----------
    shape : (H, W)
        The image grid (pixels).
    step : int
        Lattice spacing in pixels.
    forward, inverse : (Hl, Wl, 2) float64
        ``d`` and the inverse's displacement ``e`` at the nodes: the point
        ``p`` moves to ``p + d(p)``; the new pixel ``q`` shows the old
        image at ``q + e(q)``.
    """

    shape: tuple
    step: int
    forward: np.ndarray
    inverse: np.ndarray
    _inverse_jacobian: np.ndarray = None

    def map_points(self, points) -> np.ndarray:
        """Where (N, 2) points ``(x, y)`` move: ``q`` with ``q + e(q) = p``.

        Solved against the inverse field that the images are warped by, so
        moved curves sit exactly where the warped images put their edges."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.any(self.inverse):
            return pts.copy()
        guess = pts + sample_lattice(self.forward, pts, self.step)
        if self._inverse_jacobian is None:
            self._inverse_jacobian = _jacobian(self.inverse, self.step)
        return _newton(self.inverse, pts, guess, self.step, self._inverse_jacobian)

    def inverse_maps(self):
        """``(map_x, map_y)``, (H, W) float32: where each new pixel takes the old image."""
        h, w = self.shape
        hl, wl = self.inverse.shape[:2]
        dense = cv2.resize(self.inverse.astype(np.float32), (wl * self.step, hl * self.step),
                           interpolation=cv2.INTER_CUBIC)[:h, :w]
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        return xs + dense[..., 0], ys + dense[..., 1]


def sample_lattice(lattice, points, step) -> np.ndarray:
    """Bicubic samples (N, C) of an (Hl, Wl, C) lattice at (N, 2) pixel points,
    the border replicated: the values ``cv2.resize`` by ``step`` gives there."""
    u = (points + 0.5) / step - 0.5
    base = np.floor(u).astype(np.int64)
    wx, wy = _cubic_weights(u[:, 0] - base[:, 0]), _cubic_weights(u[:, 1] - base[:, 1])
    hl, wl, c = lattice.shape
    flat = lattice.reshape(-1, c)
    cols = [np.clip(base[:, 0] + j - 1, 0, wl - 1) for j in range(4)]
    out = np.zeros((len(points), c))
    for i in range(4):
        rows = np.clip(base[:, 1] + i - 1, 0, hl - 1) * wl
        row = sum(wx[j][:, None] * np.take(flat, rows + cols[j], axis=0) for j in range(4))
        out += wy[i][:, None] * row
    return out


def lattice_step(shape) -> int:
    """The lattice spacing for an image of ``shape``: ≤ :data:`LATTICE_NODES` nodes."""
    h, w = shape
    return max(1, math.ceil(math.sqrt(h * w / LATTICE_NODES)))


def lattice_points(shape, step):
    """(Hl, Wl, 2) pixel coordinates of the lattice nodes."""
    h, w = shape
    hl, wl = -(-h // step), -(-w // step)
    ys, xs = np.mgrid[0:hl, 0:wl].astype(np.float64)
    return np.stack([(xs + 0.5) * step - 0.5, (ys + 0.5) * step - 0.5], axis=-1)


def check_handles(shape, source, target):
    """Validated (K, 2) float64 sources and targets inside the image."""
    h, w = shape
    arrays = []
    for name, pts in (("source_points", source), ("target_points", target)):
        try:
            a = np.asarray(pts, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"{name} must be a K×2 array of (x, y) pixel coordinates") from None
        if a.ndim != 2 or a.shape[1] != 2 or len(a) == 0:
            raise InputError(f"{name} must be a K×2 array of (x, y) pixel coordinates, "
                             f"got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} contain NaN or infinite coordinates")
        outside = (a[:, 0] < -0.5) | (a[:, 0] > w - 0.5) | (a[:, 1] < -0.5) | (a[:, 1] > h - 0.5)
        if outside.any():
            k = int(np.argmax(outside))
            raise InputError(f"{name}[{k}] = ({a[k, 0]:g}, {a[k, 1]:g}) lies outside the "
                             f"{w}×{h} image")
        arrays.append(a)
    if len(arrays[0]) != len(arrays[1]):
        raise InputError(f"source_points has {len(arrays[0])} points and target_points "
                         f"{len(arrays[1])}; give one target per source")
    return _merge_repeated(*arrays)


def _merge_repeated(src, dst):
    """Repeated handles once each; a source repeated with another target is an error."""
    _, first, inverse = np.unique(src, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    if len(first) == len(src):
        return src, dst
    clash = np.flatnonzero(np.any(dst != dst[first[inverse]], axis=1))
    if len(clash):
        k, j = int(clash[0]), int(first[inverse[clash[0]]])
        raise InputError(f"source_points[{j}] and source_points[{k}] are the same point "
                         f"({src[k, 0]:g}, {src[k, 1]:g}) with different targets")
    keep = np.sort(first)
    return src[keep], dst[keep]


def handle_displacement(shape, source, target, stiffness=0.0, radius=None) -> Displacement:
    """The displacement moving ``source`` handles to ``target`` (see the module doc).

    Parameters
    ----------
    shape : (H, W)
    source, target : (K, 2) array_like
        Handle positions ``(x, y)`` in pixels, inside the image.
    stiffness : float ≥ 0
        Thin-plate smoothing: 0 moves every handle exactly to its target;
        larger values trade that for a smoother field (coordinates are
        normalized by the image's larger side, so it is dimensionless).
    radius : float, optional
        Fade distance in pixels from the sources' convex hull (default: see
        the module doc).

    Raises
    ------
    InputError
        Mismatched lengths, handles outside the image, a bad ``stiffness``
        or ``radius``, or a displacement that folds (not invertible).
    """
    src, dst = check_handles(shape, source, target)
    stiffness = _non_negative(stiffness, "stiffness")
    motion = dst - src
    step = lattice_step(shape)
    nodes = lattice_points(shape, step)
    forward = np.zeros(nodes.shape)
    if np.any(motion != 0):
        if radius is None:
            radius = max(MIN_RADIUS_FRACTION * min(shape),
                         RADIUS_PER_MOTION * float(np.abs(motion).max()))
        radius = _non_negative(radius, "radius")
        if radius == 0:
            raise InputError("radius must be a positive number of pixels, got 0")
        flat = nodes.reshape(-1, 2)
        alpha = _fade(_hull_distance(flat, src) / radius)
        near = alpha > 0
        spline = _thin_plate(src, motion, stiffness, float(max(shape)))
        forward.reshape(-1, 2)[near] = alpha[near, None] * spline(flat[near])
    _check_folding(forward, step)
    return Displacement(tuple(shape), step, forward, _invert(forward, nodes, step, shape))


def _non_negative(value, name):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number ≥ 0, got {value!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"{name} must be a number ≥ 0, got {value}")
    return value


def _fade(t):
    """1 at t ≤ 0, 0 at t ≥ 1, quintic smoothstep (C²) between."""
    s = np.clip(1.0 - t, 0.0, 1.0)
    return s * s * s * (s * (6 * s - 15) + 10)


def _hull_distance(points, handles):
    """Distance of each point to the convex hull of ``handles`` (0 inside)."""
    hull = cv2.convexHull(handles.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) == 1:
        return np.hypot(*(points - hull[0]).T)
    a, b = hull, np.roll(hull, -1, axis=0)
    dist = np.full(len(points), np.inf)
    for p, q in zip(a, b):
        seg = q - p
        t = np.clip(((points - p) @ seg) / max(seg @ seg, 1e-12), 0.0, 1.0)
        dist = np.minimum(dist, np.hypot(*(points - p - t[:, None] * seg).T))
    if len(hull) >= 3:
        dist[_inside_convex(points, hull)] = 0.0
    return dist


def _inside_convex(points, hull):
    """Points inside (or on) a convex polygon, either orientation."""
    a, b = hull, np.roll(hull, -1, axis=0)
    cross = np.stack([(b[k, 0] - a[k, 0]) * (points[:, 1] - a[k, 1])
                      - (b[k, 1] - a[k, 1]) * (points[:, 0] - a[k, 0]) for k in range(len(a))])
    return np.all(cross >= -1e-9, axis=0) | np.all(cross <= 1e-9, axis=0)


def _tps_kernel(r2):
    """``r² log r`` from squared distances (0 at r = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r2 > 0, 0.5 * r2 * np.log(np.maximum(r2, 1e-300)), 0.0)


def _thin_plate(src, motion, stiffness, length):
    """The thin-plate spline through ``motion`` at ``src``, as a function of (N, 2) points."""
    x = src / length
    k = len(x)
    kernel = _tps_kernel(((x[:, None] - x[None]) ** 2).sum(-1)) + stiffness * np.eye(k)
    poly = np.hstack([np.ones((k, 1)), x])
    if k < 3 or np.linalg.matrix_rank(poly) < 3:
        poly = poly[:, :1]          # collinear handles fix no affine part
    m = poly.shape[1]
    system = np.block([[kernel, poly], [poly.T, np.zeros((m, m))]])
    rhs = np.vstack([motion, np.zeros((m, 2))])
    try:
        coef = np.linalg.solve(system, rhs)
    except np.linalg.LinAlgError:
        raise InputError("the handles do not determine a displacement (repeated source "
                         "points with different targets?); raise stiffness") from None
    weights, affine = coef[:k], coef[k:]

    centres = x.astype(np.float32)
    norms = (centres ** 2).sum(1)
    weights32 = weights.astype(np.float32)

    def evaluate(points):
        p = points / length
        out = np.hstack([np.ones((len(p), 1)), p])[:, :m] @ affine
        for start in range(0, len(p), _CHUNK):
            chunk = p[start:start + _CHUNK].astype(np.float32)
            # |p − x|² = |p|² + |x|² − 2 p·x: one BLAS product per chunk
            r2 = chunk @ (-2.0 * centres.T)
            r2 += (chunk ** 2).sum(1)[:, None]
            r2 += norms[None]
            np.maximum(r2, np.float32(1e-30), out=r2)
            kernel_r2 = np.log(r2)
            kernel_r2 *= r2
            out[start:start + _CHUNK] += 0.5 * (kernel_r2 @ weights32)
        return out

    return evaluate


def _jacobian(field, step):
    """(Hl, Wl, 2, 2) Jacobian ``∂d_i/∂x_j`` of a lattice field, in pixels."""
    dy, dx = np.gradient(field, step, axis=(0, 1)) if min(field.shape[:2]) > 1 else (
        np.zeros_like(field), np.zeros_like(field))
    return np.stack([dx, dy], axis=-1)


def _check_folding(forward, step):
    jac = _jacobian(forward, step)
    det = (1 + jac[..., 0, 0]) * (1 + jac[..., 1, 1]) - jac[..., 0, 1] * jac[..., 1, 0]
    if det.min() <= 0:
        i, j = np.unravel_index(np.argmin(det), det.shape)
        raise InputError(f"the displacement folds near ({(j + 0.5) * step - 0.5:.0f}, "
                         f"{(i + 0.5) * step - 0.5:.0f}) (Jacobian determinant "
                         f"{det[i, j]:.3g} ≤ 0): move the handles less, or raise radius "
                         "or stiffness")


def _invert(forward, nodes, step, shape):
    """Inverse displacement at the nodes by Newton's method on ``x + d(x) = q``."""
    inverse = np.zeros_like(forward)
    if not np.any(forward):
        return inverse
    # only nodes within reach of a moving node can move
    reach = float(np.abs(forward).max()) + 2 * step
    moving = np.any(forward != 0, axis=-1).astype(np.uint8)
    near = cv2.dilate(moving, np.ones((2 * math.ceil(reach / step) + 1,) * 2, np.uint8)) > 0
    q = nodes[near]
    inverse[near] = _newton(forward, q, q - forward[near], step, _jacobian(forward, step)) - q
    return inverse


def _newton(field, targets, guess, step, jacobian):
    """Points ``x`` with ``x + field(x) = targets`` (bicubic field, its lattice
    ``jacobian`` from :func:`_jacobian`), from ``guess``."""
    # the field and its Jacobian sampled together: one gather per step
    both = np.concatenate([field, jacobian.reshape(*field.shape[:2], 4)], axis=2)
    x = guess
    for _ in range(NEWTON_STEPS):
        sample = sample_lattice(both, x, step)
        r = x + sample[:, :2] - targets
        if np.abs(r).max() < NEWTON_TOL:
            return x
        j = sample[:, 2:]
        a, b, c, d = 1 + j[:, 0], j[:, 1], j[:, 2], 1 + j[:, 3]
        det = a * d - b * c
        x = x - np.stack([(d * r[:, 0] - b * r[:, 1]) / det,
                          (a * r[:, 1] - c * r[:, 0]) / det], axis=1)
    raise InputError("the displacement could not be inverted (it nearly folds): "
                     "move the handles less, or raise radius or stiffness")
