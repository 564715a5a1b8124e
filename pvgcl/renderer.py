"""Rendering a hierarchical PVG: rasterize, upload, solve on the OpenCL device.

:func:`render` is the one-off call.  :class:`Renderer` is the interactive
pipeline: it keeps, per render scale, a :class:`~pvgcl.solver.MultigridSolver`
with the Dirichlet mask on the device (taken from, and given back to, the
solver pool :data:`pvgcl.solver.pool.default_pool`, so that renderers of
one size reuse device buffers), and per (levels, scale) the right-hand side
on the device and the last solution, so that a render after an edit

- re-rasterizes only the level whose change counter moved
  (``pvg.version("base" | "middle" | "top")``): the base (mask and values)
  per (base version, scale), the top-level Laplacian and curve-pixel offsets
  per (top version, kinds, scale), the middle-level regions whenever the
  middle or the top version moved (they are applied onto a copy of the cached
  top Laplacian, which is cheap, and each region's pattern is cached per
  (levels, scale) by its geometry and P, so that an edit re-rasterizes only
  the regions it changed);
- uploads only what changed (the mask, the Dirichlet values — which include
  the rendered fields' offsets, so they change with the levels — or ``f``);
- warm-starts the solver from the previous solution of the same levels and
  scale.

``Renderer.last_stats`` says what the last render did (see
:meth:`Renderer.render`).
"""
from __future__ import annotations

import time
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ._validate import MAX_ITERATIONS, RENDER_BYTES_PER_PIXEL, as_number, check_job_memory
from .device import get_context
from .errors import InputError
from .model import HierarchicalPVG
from .rasterize import (apply_middle, changed_box_between, parse_levels, rasterize_base, rendered_regions,
                        scaled_shape, top_boundary, top_laplacian)
from .solver import DEFAULT_MAX_ITER, DEFAULT_TOL, MultigridSolver
from .solver.pool import default_pool

#: Output range of a render.
CLAMP = (0.0, 1.0)


@dataclass
class _Grid:
    """Per render scale: the solver and which base it holds."""

    solver: MultigridSolver
    base_version: int = -1


@dataclass
class _System:
    """Per (kinds, scale): right-hand side and solution on the device."""

    f_key: tuple = None           # (top version, middle version) of f_dev
    f_dev: object = None          # H*W*3 float32 device array
    f_log: tuple = None           # (top version, apply_middle log) of what f_dev holds
    f_host: np.ndarray = field(default=None, repr=False)   # host buffer f is built in
    state: object = None          # padded planar solution (solver.new_state())
    solved_for: tuple = None      # (values key, f_key) the state solves
    image: object = field(default=None, repr=False)   # the last render, on the device
    patterns: dict = field(default_factory=dict)   # region pattern cache (apply_middle)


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
        self._grids: dict = {}
        self._tops: dict = {}
        self._systems: dict = {}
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
        pvg = self.pvg
        kinds = parse_levels(levels)
        shape = scaled_shape(pvg, scale)
        check_job_memory(shape, RENDER_BYTES_PER_PIXEL, "rendering")
        scale = float(scale)
        times = dict.fromkeys(("base", "top", "middle", "upload", "solve"), 0.0)
        uploaded, rasterized = [], []

        grid = self._grids.get(scale)
        if grid is None:
            grid = self._grids[scale] = _Grid(default_pool.take(self.ctx, shape))
        solver = grid.solver
        key = (kinds, scale)
        vb, vt, vm = pvg.version("base"), pvg.version("top"), pvg.version("middle")
        # The curves are rasterized in a worker thread while this one does the
        # top and middle levels: they are independent, numpy and OpenCV
        # release the GIL, and the device is idle until both are uploaded.
        mask_changed = grid.base_version != vb
        base_job = _BASE_WORKER.submit(_timed, rasterize_base, pvg, scale) if mask_changed else None

        top = self._tops.get(key)
        # off the PVG's own grid the offsets are made for the render's curve pixels
        top_key = vt if shape == pvg.shape else (vt, vb)
        if top is None or top[0] != top_key:
            t = time.perf_counter()
            top = self._tops[key] = (top_key, top_laplacian(pvg, kinds, scale),
                                     top_boundary(pvg, kinds, scale))
            times["top"] = time.perf_counter() - t
            rasterized.append("top")
        _, top_f, offsets = top

        system = self._systems.get(key)
        if system is None:
            system = self._systems[key] = _System()
        changed = None                  # box where f differs from what the state solves
        if system.f_key != (vt, vm):
            t = time.perf_counter()
            log = []
            if rendered_regions(pvg, kinds):
                # apply_middle writes into f: the cached top level stays intact
                # (a buffer kept per system: a fresh 12 MB one costs its page faults)
                if system.f_host is None or system.f_host.shape != top_f.shape:
                    system.f_host = np.empty_like(top_f)
                np.copyto(system.f_host, top_f)
                f = apply_middle(system.f_host, pvg, kinds, scale, cache=system.patterns, log=log)
            else:
                f = top_f                       # nothing to apply: upload it as it is
                system.patterns.clear()         # (as apply_middle prunes unused patterns)
            # With the same top level, the regions that changed bound where f
            # did (the state must solve the f before this edit).
            if system.f_log is not None and system.f_log[0] == vt and system.solved_for \
                    is not None and system.solved_for[1] == system.f_key:
                changed = changed_box_between(system.f_log[1], log)
            system.f_log = (vt, log)
            times["middle"] = time.perf_counter() - t
            rasterized.append("middle")
            t = time.perf_counter()
            # f is float32 and contiguous: a view, no copy
            flat = np.ascontiguousarray(f, dtype=np.float32).ravel()
            if system.f_dev is None:
                system.f_dev = self.ctx.to_device(flat)
            else:
                # no wait: f (system.f_host or the cached top level) is not
                # written again before this render's solve has finished
                system.f_dev.set(flat, queue=self.ctx.queue, async_=True)
            times["upload"] += time.perf_counter() - t
            system.f_key = (vt, vm)
            uploaded.append("f")

        # Dirichlet values: the curves' colours plus the rendered top-level
        # fields' offsets on the curve pixels (see pvgcl.rasterize).
        if base_job is not None:
            (grid.mask, grid.values), times["base"] = base_job.result()
            grid.base_version = vb
            rasterized.append("base")
        values_key = (vb, None if offsets is None else (vt, kinds))
        if mask_changed or grid.values_key != values_key:
            t = time.perf_counter()
            if mask_changed:
                solver.set_mask(grid.mask, None)
                uploaded.append("mask")
            # the values of the mask pixels alone (what the solver keeps)
            index = solver.mask_index
            values = grid.values.reshape(-1, 3)[index]
            if offsets is not None:
                values += offsets.reshape(-1, 3)[index]
            solver.set_values(values)
            uploaded.append("values")
            times["upload"] += time.perf_counter() - t
            grid.values_key = values_key

        stats = {"uploaded": uploaded, "rasterized": rasterized, "times": times,
                 "shape": shape, "kinds": sorted(kinds)}
        solved_for = (values_key, system.f_key)
        if system.solved_for == solved_for and system.image is not None:
            image = system.image.get(queue=self.ctx.queue)
            stats.update(iterations=0, coarse_iterations=0, window_iterations=0, window=None,
                         vcycles=0, converged=True, residual=0.0, warm=True, cached=True)
        else:
            warm = system.state is not None
            if not warm:
                system.state = solver.new_state()
            t = time.perf_counter()
            # The state holds the current Dirichlet values when it was solved
            # with them: an edit of f alone needs no merge, and the box where
            # f changed lets the solver do a window around it first.
            same_values = warm and system.solved_for is not None \
                and system.solved_for[0] == values_key
            # The half-resolution correction of a warm start pays after edits
            # of f (a region's or field's change is mostly smooth), not after
            # a curve edit, whose error sits at the curve (docs/performance.md).
            res = solver.solve(system.f_dev, x0=system.state if warm else None, download=False,
                               out=system.state, tol=self.tol, max_iter=self.max_iter,
                               clamp=CLAMP, warm_correction="base" not in rasterized,
                               merge=not same_values, changed=changed if same_values else None)
            system.image = res.u
            image = res.u.get(queue=self.ctx.queue)
            times["solve"] = time.perf_counter() - t
            system.solved_for = solved_for
            stats.update(iterations=res.iterations, coarse_iterations=res.coarse_iterations,
                         window_iterations=res.window_iterations, window=res.window,
                         vcycles=res.vcycles,
                         converged=res.converged, residual=res.residual, warm=warm,
                         cached=False)
        times["total"] = time.perf_counter() - t_start
        self.last_stats = stats
        return image


#: One worker: rasterizes the base level while the caller does the others.
_BASE_WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pvgcl-base")


def _timed(fn, *args):
    """``(fn(*args), seconds it took)``."""
    t = time.perf_counter()
    return fn(*args), time.perf_counter() - t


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
