"""Rendering a hierarchical PVG: build the system, upload, solve on the OpenCL device.

:func:`render` is the one-off call.  :class:`Renderer` is the interactive
pipeline: per (levels, scale) a :class:`~pvgcl.rasterize.SystemBuilder`
rebuilds only the levels an edit changed; per render scale a
:class:`~pvgcl.solver.MultigridSolver` holds the Dirichlet mask on the device
(taken from, and given back to, the solver pool
:data:`pvgcl.solver.pool.default_pool`, so that renderers of one size reuse
device buffers).  A render uploads only what changed (the mask, the Dirichlet
values, ``f``) and warm-starts the solver from the previous solution of the
same levels and scale; after an edit of ``f`` alone the solver first solves a
window around the box where it changed.

``Renderer.last_stats`` says what the last render did (see
:meth:`Renderer.render`).
"""
from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from ._validate import MAX_ITERATIONS, RENDER_BYTES_PER_PIXEL, as_number, check_job_memory
from .device import get_context
from .errors import InputError
from .model import HierarchicalPVG
from .rasterize import BaseState, SystemBuilder, parse_levels, scaled_shape
from .solver import DEFAULT_MAX_ITER, DEFAULT_TOL, MultigridSolver
from .solver.pool import default_pool

#: Output range of a render.
CLAMP = (0.0, 1.0)


@dataclass(frozen=True)
class RenderKey:
    """What a render is of: the primitive kinds and the scale."""

    kinds: frozenset
    scale: float


@dataclass
class _Grid:
    """Per render scale: the solver, what it holds, and the base level."""

    solver: MultigridSolver
    base: BaseState = field(default_factory=BaseState)
    mask_version: int = -1        # base version of the mask on the device
    values_version: object = None  # SystemUpdate.values_version of the values there


@dataclass
class _Solved:
    """What a solution state solves: the values and f versions."""

    values_version: object
    f_version: int


@dataclass
class _System:
    """Per RenderKey: the builder, f and the solution on the device."""

    builder: SystemBuilder
    f_dev: object = None          # H*W*3 float32 device array
    f_version: int = -1           # of f_dev
    state: object = None          # padded planar solution (solver.new_state())
    solved: _Solved = None        # what state solves
    image: object = field(default=None, repr=False)   # the last render, on the device


class Renderer:
    """Incremental renderer of one :class:`~pvgcl.model.HierarchicalPVG`.

    Parameters
    ----------
    pvg : HierarchicalPVG
    device : optional
        Device specification (see :func:`pvgcl.device.get_context`).
    tol, max_iter :
        Solver stop criteria (see :meth:`MultigridSolver.solve`).

    Attributes
    ----------
    last_stats : dict or None
        After each :meth:`render`: ``iterations``, ``coarse_iterations`` (of a
        nested-iteration cold start or a warm start's correction),
        ``window_iterations`` and ``window`` (of the window solved first
        after a local edit of f, see :meth:`MultigridSolver.solve`),
        ``vcycles``, ``converged``,
        ``residual`` (error estimate), ``warm`` (warm-started), ``cached``
        (nothing changed: the previous image was returned), ``uploaded``
        (list among ``"mask"``, ``"values"``, ``"f"``), ``rasterized`` (list
        among ``"base"``, ``"top"``, ``"middle"``), ``times`` (seconds per phase:
        ``base``, ``top``, ``middle``, ``upload``, ``solve`` (includes the
        download), ``total``).
    """

    def __init__(self, pvg, device=None, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER):
        if not isinstance(pvg, HierarchicalPVG):
            raise InputError(f"Renderer needs a HierarchicalPVG, got {type(pvg).__name__}")
        self.pvg = pvg
        self.ctx = get_context(device)
        self.tol = as_number(tol, "tol", 0.0, 1.0, low_open=True)
        self.max_iter = as_number(max_iter, "max_iter", 1, MAX_ITERATIONS, integer=True)
        self._grids: dict = {}          # scale -> _Grid
        self._systems: dict = {}        # RenderKey -> _System
        self.last_stats = None
        # the solvers go back to the pool when the renderer is collected
        weakref.finalize(self, _give_back, self._grids)

    def close(self):
        """Give the solvers (the device buffers of the mask and the multigrid
        levels) back to :data:`pvgcl.solver.pool.default_pool` now rather
        than when the renderer is collected.  A later :meth:`render` takes
        them again (re-uploading the mask); cached images and warm-start
        states are kept."""
        _give_back(self._grids)

    def render(self, levels=None, scale=1.0):
        """Render the chosen levels.

        Parameters
        ----------
        levels : None, str or iterable of str
            See :func:`pvgcl.rasterize.parse_levels`; default all.
        scale : float
            Render size relative to the PVG grid.

        Returns
        -------
        (H, W, 3) float32 ndarray in [0, 1]
        """
        t_start = time.perf_counter()
        kinds = parse_levels(levels)
        shape = scaled_shape(self.pvg, scale)
        check_job_memory(shape, RENDER_BYTES_PER_PIXEL, "rendering")
        key = RenderKey(kinds, float(scale))
        grid = self._grids.get(key.scale)
        if grid is None:
            grid = self._grids[key.scale] = _Grid(default_pool.take(self.ctx, shape))
        system = self._systems.get(key)
        if system is None:
            # builders of one scale share its base level (as its solver holds one mask)
            system = self._systems[key] = _System(
                SystemBuilder(self.pvg, kinds, key.scale, grid.base))
        update = system.builder.update()
        times = dict(update.times, upload=0.0, solve=0.0)
        t = time.perf_counter()
        uploaded = self._upload(grid, system, update)
        times["upload"] = time.perf_counter() - t
        stats = {"uploaded": uploaded, "rasterized": update.rasterized, "times": times,
                 "shape": shape, "kinds": sorted(kinds)}
        t = time.perf_counter()
        image = self._solve(grid.solver, system, update, stats)
        times["solve"] = time.perf_counter() - t if not stats["cached"] else 0.0
        times["total"] = time.perf_counter() - t_start
        self.last_stats = stats
        return image

    def _upload(self, grid, system, update) -> list:
        """Move what the device lacks of ``update`` there; what was uploaded."""
        uploaded = []
        if system.f_version != update.f_version:
            if system.f_dev is None:
                system.f_dev = self.ctx.to_device(update.f)
            else:
                # no wait: the builder does not write this f again before
                # this render's solve has finished
                system.f_dev.set(update.f, queue=self.ctx.queue, async_=True)
            system.f_version = update.f_version
            uploaded.append("f")
        solver = grid.solver
        if grid.mask_version != update.mask_version:
            solver.set_mask(update.mask, None, index=update.index)
            grid.mask_version, grid.values_version = update.mask_version, None
            uploaded.append("mask")
        if grid.values_version != update.values_version:
            solver.set_values(update.values)
            grid.values_version = update.values_version
            uploaded.append("values")
        return uploaded

    def _solve(self, solver, system, update, stats):
        """Solve for ``update`` from the system's state (unless it solves it
        already); the image, ``stats`` filled in."""
        solved = _Solved(update.values_version, update.f_version)
        if system.solved == solved and system.image is not None:
            stats.update(iterations=0, coarse_iterations=0, window_iterations=0, window=None,
                         vcycles=0, converged=True, residual=0.0, warm=True, cached=True)
            return system.image.get(queue=self.ctx.queue)
        warm = system.state is not None
        if not warm:
            system.state = solver.new_state()
        # The state holds the current Dirichlet values when it was solved
        # with them: an edit of f alone needs no merge, and the box where f
        # changed lets the solver do a window around it first (the state must
        # solve the f the box is relative to).
        same_values = warm and system.solved is not None \
            and system.solved.values_version == update.values_version
        box = (update.f_box if same_values and update.f_box_since is not None
               and system.solved.f_version == update.f_box_since else None)
        # The half-resolution correction of a warm start pays after edits of
        # f (a region's or field's change is mostly smooth), not after a curve
        # edit, whose error sits at the curve (docs/performance.md).
        res = solver.solve(system.f_dev, x0=system.state if warm else None, download=False,
                           out=system.state, tol=self.tol, max_iter=self.max_iter, clamp=CLAMP,
                           warm_correction="base" not in update.rasterized,
                           merge=not same_values, changed=box)
        system.image = res.u
        system.solved = solved
        stats.update(iterations=res.iterations, coarse_iterations=res.coarse_iterations,
                     window_iterations=res.window_iterations, window=res.window,
                     vcycles=res.vcycles, converged=res.converged, residual=res.residual,
                     warm=warm, cached=False)
        return res.u.get(queue=self.ctx.queue)


def _give_back(grids):
    for grid in grids.values():
        default_pool.give(grid.solver)
    grids.clear()


def render(pvg, levels=None, scale=1.0, device=None):
    """Render a PVG once.

    Parameters
    ----------
    pvg : HierarchicalPVG
    levels : None, str or iterable of str
        See :func:`pvgcl.rasterize.parse_levels`; default all levels.
    scale : float
        Render size relative to the PVG grid.
    device : optional
        Device specification (see :func:`pvgcl.device.get_context`).

    Returns
    -------
    (H, W, 3) float32 ndarray in [0, 1]
        The solution of :func:`pvgcl.rasterize.rasterize`'s system, clamped.
    """
    renderer = Renderer(pvg, device=device)
    try:
        return renderer.render(levels=levels, scale=scale)
    finally:
        renderer.close()
