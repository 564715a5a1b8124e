"""Synthetic curve-like Dirichlet systems for the solver's tests and benchmark.

Random scattered constraint pixels make a misleading benchmark (easy for
iterative, hard for direct solvers), so these systems look like rasterised
diffusion curves: random smooth closed and open curves, each with two sides
carrying different, slowly varying colours (rasterized by
:func:`pvgcl.rasterize.rasterize`), plus a smooth random Laplacian like a
residual field.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

def _closed_curve(rng, H, W):
    t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    r0 = rng.uniform(0.08, 0.3) * min(H, W)
    r = r0 * (1 + sum(rng.uniform(-0.25, 0.25) / k * np.cos(k * t + rng.uniform(0, 6.3))
                      for k in range(2, 6)))
    cx, cy = rng.uniform(0.15, 0.85) * W, rng.uniform(0.15, 0.85) * H
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1), True


def _open_curve(rng, H, W):
    # Cubic Bezier through random control points.
    ctrl = rng.uniform(0, 1, (4, 2)) * [W, H]
    t = np.linspace(0, 1, 4000)[:, None]
    pts = ((1 - t) ** 3 * ctrl[0] + 3 * (1 - t) ** 2 * t * ctrl[1]
           + 3 * (1 - t) * t ** 2 * ctrl[2] + t ** 3 * ctrl[3])
    return pts, False


def curve_system(shape, seed=0, coverage=0.03, f_scale=2e-3):
    """A two-sided curve Dirichlet system: :func:`synthetic_pvg` rasterized.

    Parameters
    ----------
    shape : (H, W)
    seed : int
    coverage : float
        Target fraction of Dirichlet pixels.
    f_scale : float
        Amplitude of the smooth random Laplacian (colour units per pixel²).

    Returns
    -------
    mask : (H, W) bool
    values : (H, W, 3) float32 in [0, 1]
    f : (H, W, 3) float32
    """
    from ..rasterize import rasterize
    H, W = shape
    system = rasterize(synthetic_pvg(W, H, seed=seed, coverage=coverage, n_regions=0,
                                     residual_scale=f_scale))
    return system.mask, system.values, system.laplacian


def synthetic_pvg(width, height, seed=0, coverage=0.03, n_regions=6, residual_scale=1e-3):
    """A :class:`~pvgcl.model.HierarchicalPVG` with random two-sided curves,
    overlapping highlight/shadow regions and a smooth residual field.

    Curves are added until the rasterized mask covers about ``coverage`` of
    the pixels.  Used by the render tests and ``bench/render.py``.
    """
    from ..model import HierarchicalPVG
    from ..rasterize import rasterize_base

    rng = np.random.default_rng(seed)
    pvg = HierarchicalPVG(width, height)
    H, W = height, width
    batch = max(1, int(coverage * H * W / (4 * 0.2 * (H + W))))
    while True:
        for _ in range(batch):
            pts, closed = (_closed_curve if rng.random() < 0.5 else _open_curve)(rng, H, W)
            pts = pts[:: max(1, len(pts) // 200)]
            if closed:
                pts = np.vstack([pts, pts[:1]])
            n = len(pts)
            s = np.linspace(0, 1, n)[:, None]
            colours = []
            for _side in range(2):
                c0, c1 = rng.uniform(0.05, 0.95, 3), rng.uniform(0.05, 0.95, 3)
                colours.append(c0 + (c1 - c0) * (0.5 - 0.5 * np.cos(2 * np.pi * s)))
            pvg.add_curve(pts, left=colours[0], right=colours[1])
        if rasterize_base(pvg)[0].mean() >= coverage:
            break
        batch = max(1, batch // 2)
    for _ in range(n_regions):
        add_random_region(pvg, rng)
    noise = rng.standard_normal((H, W, 3))
    sigma = max(min(H, W) / 64, 1.0)
    field = np.stack([ndimage.gaussian_filter(noise[..., c], sigma) for c in range(3)], -1)
    field *= residual_scale / max(np.abs(field).max(), 1e-12)
    pvg.set_field("residual", field.astype(np.float32))
    return pvg


def add_random_region(pvg, rng):
    """Add one random elliptic highlight or shadow region (the paper's mesa profile: an
    edit of f alone, for the window-solve benchmarks)."""
    H, W = pvg.height, pvg.width
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    rx, ry = rng.uniform(0.05, 0.15, 2) * [W, H]
    cx, cy = rng.uniform(0.2, 0.8) * W, rng.uniform(0.2, 0.8) * H
    poly = np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], 1)
    kind = "highlight" if rng.random() < 0.5 else "shadow"
    strength = rng.uniform(0.5, 2.0) * 1e-3 * rx * ry * np.pi
    lap = np.full(3, strength if kind == "highlight" else -strength)
    return pvg.add_region(poly, laplacian=lap, kind=kind, opacity=rng.uniform(0.5, 1.0), profile="mesa")
