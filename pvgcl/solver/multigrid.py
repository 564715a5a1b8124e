"""Multigrid-preconditioned conjugate gradient on an OpenCL device.

The host code only allocates buffers, uploads, launches the kernels of
``kernels/multigrid.cl`` and reads back a 16-byte control block after a
batch of iterations; all arithmetic, the CG dot products and the
convergence test run on the device.  The parts:

- :mod:`.contract`: the layout constants and kernel signatures shared with
  the kernels;
- :mod:`.hierarchy`: the grid levels and the V-cycle over them;
- :mod:`.plan`: launches bound by name, recorded into per-iteration plans,
  observed by profilers (:meth:`MultigridSolver.observe_launches`);
- :mod:`.pcg`: the PCG iteration and its stop;
- :mod:`.strategies`: how a solve starts (nested iteration, pull-push,
  warm start with a two-grid correction, window solve after a local change).

The default ``tol = 0.1/255`` on the V-cycle's error estimate keeps the
true max error under the 0.5/255 target (``docs/performance.md``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..device import get_context
from ..errors import InputError
from .contract import NCH, SIGNATURES, build_options
from .hierarchy import WG_SIZE, allocate_levels, build_masks, relaid_levels, roundup
from .pcg import PCG, Stop
from .plan import Launcher
from .reference import ISLAND_PIN_VALUE, check_inputs, pin_islands
from .strategies import Strategies, window_box

try:
    import pyopencl as cl
    import pyopencl.array as cla
except Exception:  # pragma: no cover - device.get_context reports it
    cl = cla = None

#: Default stop tolerance on the multigrid error estimate (colour units 0..1):
#: the 0.5/255 target over the measured worst ratio (4) of true error to
#: estimate, rounded down.
DEFAULT_TOL = 0.1 / 255
DEFAULT_MAX_ITER = 50
#: Pixels per work-item (explicit SIMD width, -DVW): CPU drivers only
#: vectorise reliably with explicit vector types; GPUs prefer short vectors.
CPU_VECTOR_WIDTH, GPU_VECTOR_WIDTH = 16, 4
#: Work-items per work-group of mg_scatter_dirichlet.
SCATTER_WG = 256


@dataclass
class SolveResult:
    """Outcome of :meth:`MultigridSolver.solve`.

    Attributes
    ----------
    u : (H, W, 3) float32 ndarray, or pyopencl Array of that shape if not downloaded
    iterations : int
        CG iterations (solution updates).
    vcycles : int
        V-cycles applied (iterations + the one that confirmed convergence).
    residual : float
        Final multigrid error estimate ``max |M⁻¹ r|`` (colour units).
    converged : bool
        Whether ``residual <= tol`` was reached within ``max_iter``.
    state : pyopencl Array
        The padded planar solution buffer (``out``, or the solver's own one,
        which the next solve without ``out`` overwrites); pass it as ``x0``
        (and ``out``) to warm-start a later solve in place.
    coarse_iterations : int
        Half-resolution PCG iterations (each about 1/4 of a finest-level
        one) of the nested-iteration cold start or of the warm-start
        correction, else 0.
    window_iterations : int
        PCG iterations of the window solved first (``changed``), each
        costing the window's share of a full one; 0 without one.
    window : (y0, y1, x0, x1) or None
        That window.
    """

    u: object
    iterations: int
    vcycles: int
    residual: float
    converged: bool
    state: object = field(default=None, repr=False)
    coarse_iterations: int = 0
    window_iterations: int = 0
    window: tuple = None


class MultigridSolver:
    """Masked geometric multigrid + PCG for one image shape, buffers on device.

    Parameters
    ----------
    ctx : DeviceContext, device specification or None
        See :func:`pvgcl.device.get_context`.
    shape : (H, W)
        Image size in pixels.
    vector_width : {4, 8, 16}, optional
        Pixels per work-item (default 16 on CPUs, 4 on GPUs).
    inline_vector_ops : bool, optional
        See :meth:`pvgcl.device.DeviceContext.program` (default: on CPUs);
        off, the kernels use the standard built-ins as on GPUs.

    Examples
    --------
    >>> s = MultigridSolver(None, (256, 256))          # doctest: +SKIP
    >>> s.set_mask(mask, values)                         # doctest: +SKIP
    >>> res = s.solve(f)                                 # doctest: +SKIP
    """

    def __init__(self, ctx, shape, vector_width=None, inline_vector_ops=None):
        self.ctx = get_context(ctx)
        try:
            H, W = (int(s) for s in shape)
        except (TypeError, ValueError):
            raise InputError(f"shape must be (H, W), got {shape!r}") from None
        if H < 1 or W < 1:
            raise InputError(f"shape must be positive, got {(H, W)}")
        self.shape = self.capacity = (H, W)    # capacity: the shape allocated for
        if vector_width is None:
            vector_width = GPU_VECTOR_WIDTH if self.ctx.gpu_code_paths else CPU_VECTOR_WIDTH
        if vector_width not in (4, 8, 16):
            raise InputError(f"vector_width must be 4, 8 or 16, got {vector_width!r}")
        self.vw = int(vector_width)
        program = self._build(inline_vector_ops)
        self.launcher = Launcher(self.ctx.queue, program)
        self.levels = self._allocated_levels = allocate_levels(self.ctx, self.shape, self.vw,
                                                              self.wg)
        self.pcg = PCG(self.ctx, self.launcher, self.levels, self.red_wg)
        fine, half = self.levels[0], self.levels[1]
        self._own_x = self.x = self.ctx.zeros(NCH * fine.plane, np.float32)
        self.interleaved = cla.empty(self.ctx.queue, H * W * NCH, np.float32)  # f / x0 upload
        # the half-resolution problem of the nested start and the correction
        self.xc = self.ctx.zeros(NCH * half.plane, np.float32)
        self.fc = self.ctx.zeros(half.H * half.W * NCH, np.float32)
        self.values = self.dirichlet_index = None       # set_mask: per mask pixel
        self.n_free = None
        self.pinned = False
        self.host_mask = None           # the Dirichlet mask set (host), for windows
        self.mask_version = 0           # counts set_mask calls
        self.strategies = Strategies(
            lambda: MultigridSolver(self.ctx, self.shape, vector_width=self.vw))

    def _build(self, inline_vector_ops):
        """Build the program with the largest power-of-two reduction size (at
        most 256) that the device and every kernel accept; sets ``red_wg``
        and the 2-D work-group size ``wg``."""
        limit = self.ctx.max_work_group_size
        while True:
            self.red_wg = 1 << (int(min(256, limit)).bit_length() - 1)
            self.wg = min(WG_SIZE, self.red_wg)
            program = self.ctx.program("multigrid", build_options(self.vw, self.red_wg),
                                       inline_vector_ops=inline_vector_ops)
            # a kernel may accept smaller work-groups than the device (GPU
            # register use, CL_KERNEL_WORK_GROUP_SIZE): rebuild for them
            limit = self.ctx.kernel_work_group_limit(
                cl.Kernel(program, name) for name in SIGNATURES)
            if limit >= self.red_wg:
                return program

    @property
    def red_items(self) -> int:
        """Work-items of the first stage of the CG reductions."""
        return self.pcg.red_items

    @red_items.setter
    def red_items(self, n):
        self.pcg.red_items = n

    def reshape(self, shape):
        """Use the solver for a grid of ``shape`` (at most the allocated
        ``capacity`` each side) without reallocating: the levels are laid out
        anew in the same buffers, their padding zeroed, the iteration plans
        re-armed with the same kernel objects.  :meth:`set_mask` must follow.
        States from :meth:`new_state` keep their (full) size; their part in
        use is the new layout's."""
        H, W = (int(v) for v in shape)
        if not (1 <= H <= self.capacity[0] and 1 <= W <= self.capacity[1]):
            raise InputError(f"shape {(H, W)} exceeds the solver's capacity {self.capacity}")
        if (H, W) == self.shape:
            return
        self.levels = relaid_levels(self.ctx, (H, W), self._allocated_levels)
        self.pcg.relayout(self.levels)
        self.pcg.zero_vectors()
        self.ctx.fill(self.xc[:NCH * self.levels[1].plane], 0)
        self.shape = (H, W)
        self.n_free = None

    def record_plans(self):
        """Record the iteration plans now (they are otherwise recorded by
        the first solve that needs them)."""
        for top, x in ((0, self._own_x), (1, self.xc)):
            for parity in (0, 1):
                self.pcg.plan(top, parity, x)

    def device_bytes(self) -> int:
        """Bytes of the solver's own device buffers, each counted once (a
        window solver's not included)."""
        arrays = [self.x, self.interleaved, self.xc, self.fc, self.values, self.dirichlet_index,
                  self.pcg.part, self.pcg.part2, self.pcg.cg, self.pcg.ctl]
        arrays += [buf for lv in self._allocated_levels for buf in (lv.sd, lv.r, lv.e, lv.e2,
                                                                      lv.w, lv.dm)]
        arrays += [a for r2, p, q in self.pcg.vectors.values() for a in (r2, *p, q)]
        unique = {id(a): a for a in arrays if a is not None}
        return sum(a.nbytes for a in unique.values())

    def observe_launches(self, observer):
        """Report every kernel launch of this solver to ``observer``.

        Parameters
        ----------
        observer : callable or None
            Called as ``observer(name, args, event)`` after each launch:
            the kernel's name, its arguments in the kernel's order (buffers
            as ``pyopencl.Buffer``; names in
            :data:`pvgcl.solver.contract.SIGNATURES`) and the launch's
            ``pyopencl.Event`` (with profiling information when the
            context's queue has profiling enabled).  ``None`` stops the
            reports.  Used by :mod:`pvgcl.benchmark` for per-kernel times
            and traffic.
        """
        self.launcher.observer = observer

    # ------------------------------------------------------------------ mask
    def set_mask(self, mask, values, index=None):
        """Upload the Dirichlet mask and values; rebuild the coarse masks.

        Parameters
        ----------
        mask : (H, W) bool
            True on Dirichlet pixels.  An empty mask is pinned as documented
            in :mod:`pvgcl.solver.reference`.
        values : (H, W, 3) float32, (n, 3) float32, or None
            Dirichlet values: an image (read on the mask), or those of the n
            mask pixels in row-major order (``values_image[mask]``); None:
            none, for guesses that carry them (``solve(merge=False)``).
        index : (n,) int, optional
            ``np.flatnonzero(mask)``, when the caller has it already.
        """
        mask = check_inputs(mask, None)[0]
        if mask.shape != self.shape:
            raise InputError(f"mask has shape {mask.shape}, solver was built for {self.shape}")
        if index is None:
            index = np.flatnonzero(mask).astype(np.int32)
        else:
            index = np.asarray(index, dtype=np.int32)
            if index.shape != (np.count_nonzero(mask),):
                raise InputError(f"index must hold the {np.count_nonzero(mask)} mask pixels, "
                                 f"got shape {index.shape}")
        pinned = len(index) == 0
        if pinned:
            mask, _, _ = pin_islands(mask, np.zeros(mask.shape + (NCH,), np.float32))
            index = np.zeros(1, np.int32)
        # validated before anything is uploaded: a bad input changes nothing
        compact = None if values is None else self._mask_pixel_values(values, index, pinned)
        self.pinned = pinned
        q = self.ctx.queue
        # Coarse masks and the sd planes are built on the device from the
        # 1-byte mask (host numpy took ~50 ms at 1024²).
        # Uploads do not wait for the queue (the device may still be busy):
        # the host arrays are the solver's own copies, kept until replaced.
        self.host_mask = mask = mask if pinned else mask.copy()
        self.mask_version += 1
        self.levels[0].dm[:mask.size].set(mask.view(np.uint8).ravel(), queue=q, async_=True)
        build_masks(self.launcher, self.levels)
        self._index_host = index
        if self.dirichlet_index is None or self.dirichlet_index.size < len(index):
            self.dirichlet_index = self.ctx.empty(len(index), np.int32)
            self.values = self.ctx.empty(len(index) * NCH, np.float32)
        self.dirichlet_index[:len(index)].set(index, queue=q, async_=True)
        self.n_free = mask.size - len(index)
        if compact is not None:
            self._upload_values(compact)

    @property
    def mask_index(self):
        """Row-major indices of the mask pixels set (int32): the order of the
        (n, 3) values :meth:`set_values` takes."""
        if self.n_free is None:
            raise InputError("set_mask must be called first")
        return self._index_host

    def set_values(self, values):
        """Upload new Dirichlet values for the mask already set (no mask rebuild).

        Parameters
        ----------
        values : (H, W, 3) float32, or (n, 3) float32
            As for :meth:`set_mask`.
        """
        if self.n_free is None:
            raise InputError("set_mask must be called before set_values")
        self._upload_values(self._mask_pixel_values(values, self._index_host, self.pinned))

    def _mask_pixel_values(self, values, index, pinned):
        """The validated values of the mask pixels ``index``, a new flat
        float32 array, from an (H, W, 3) image (checked whole) or an (n, 3)
        array; the pinned pixel of an empty mask takes ISLAND_PIN_VALUE."""
        values = np.asarray(values, dtype=np.float32)
        n = len(index)
        image = values.shape == self.shape + (NCH,)
        if not image and values.shape != (n, NCH) and not (pinned and values.shape == (0, NCH)):
            raise InputError(f"values must have shape {self.shape + (NCH,)} or ({n}, 3) "
                             f"(one per mask pixel), got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise InputError("values contains NaN or infinite values")
        if pinned:
            return np.full(NCH, ISLAND_PIN_VALUE, np.float32)
        return (values.reshape(-1, NCH)[index] if image else np.array(values)).ravel()

    def _upload_values(self, compact):
        """Upload the mask pixels' values without waiting (kept as the
        solver's own until replaced)."""
        self._values_host = compact
        self.values[:compact.size].set(compact, queue=self.ctx.queue, async_=True)

    # ----------------------------------------------------------------- solve
    def solve(self, f, x0=None, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER, out=None,
              download=True, clamp=None, initial="coarse", warm_correction=True, merge=True,
              changed=None):
        """Solve for the current mask.

        Parameters
        ----------
        f : (H, W, 3) float32 ndarray or pyopencl Array of H*W*3 float32
            Right-hand side (Laplacian) on the free pixels.
        x0 : None, (H, W, 3) ndarray, SolveResult or padded planar pyopencl Array
            Initial guess on the free pixels (warm start); ``None``: cold
            start (see ``initial``).
        tol : float
            Stop when the error estimate ``max |M⁻¹ r|`` ≤ ``tol``.
        max_iter : int
            Maximum CG iterations.
        out : padded planar pyopencl Array, optional
            Buffer to hold the solution (default: the solver's own).  Passing
            the same array as ``x0`` and ``out`` warm-starts in place.
        download : bool or None
            Return ``u`` as a numpy array (False: a device array; None: no
            ``u`` at all, the solution is in ``state``).
        clamp : (lo, hi) or None
            Clamp ``u`` to this range when unpacking.
        initial : {"coarse", "pullpush", "zero"}
            Cold-start guess (``x0=None``): nested iteration from a loose
            solve of the half-resolution problem, the pull-push fill of the
            Dirichlet values, or zero.
        warm_correction : bool
            With ``x0``: first correct it by a few half-resolution PCG
            iterations on its residual (a two-grid correction).
        merge : bool
            Write the Dirichlet values into the guess.  False only for a
            device state ``x0`` that already holds the current ones (the
            state of a solve since which they have not changed).
        changed : (y0, y1, x0, x1) or None
            With ``x0`` the solution for another ``f``: the box (rows y0 to
            y1 - 1, columns x0 to x1 - 1) outside which ``f`` is unchanged.
            A window around it is solved first (see the module notes) when
            it is small enough.

        Returns
        -------
        SolveResult
        """
        if self.n_free is None:
            raise InputError("call set_mask(mask, values) before solve()")
        if initial not in self.strategies.cold:
            raise InputError(f"initial must be 'coarse', 'pullpush' or 'zero', got {initial!r}")
        stop = Stop(float(tol), int(max_iter))
        if isinstance(x0, SolveResult):
            x0 = x0.state
        if out is not None and (out.size != self._own_x.size or out.dtype != np.float32):
            raise InputError("out must be a padded planar float32 array from this solver")
        self.x = self._own_x if out is None else out
        merge = self._load_guess(x0) or merge
        if merge:
            n = len(self._index_host)
            self.launcher.launch("mg_scatter_dirichlet", (roundup(n, SCATTER_WG),), (SCATTER_WG,),
                                 x=self.x, index=self.dirichlet_index, values=self.values, n=n,
                                 **self.levels[0].size())
        deep = len(self.levels) > 2
        box = window_box(changed, self.shape) if x0 is not None and deep else None
        strategy = self.strategies.choose(x0 is not None, initial, warm_correction, box, deep)
        strategy.guess(self)
        if self.n_free == 0:
            return self._result(0, 0, 0.0, True, download, clamp)
        f_dev = self._upload_f(f)
        prep = strategy.prepare(self, f_dev, stop)
        out = self.pcg.run(0, self.x, f_dev, stop, strategy.expect)
        res = self._result(out.iterations, out.vcycles, out.residual, out.converged, download,
                           clamp)
        res.coarse_iterations = prep.coarse_iterations
        res.window_iterations, res.window = prep.window_iterations, prep.window
        return res

    def _load_guess(self, x0) -> bool:
        """Put the guess into x (zero without one); True when the Dirichlet
        values must be written into it (a guess from the host or none)."""
        q = self.ctx.queue
        fine = self.levels[0]
        if x0 is None:
            self.ctx.fill(self.x, 0.0)
            return True
        if isinstance(x0, np.ndarray):
            _, _, x0 = check_inputs(np.zeros(self.shape, bool), None, x0)
            self.interleaved[:x0.size].set(x0.ravel(), queue=q)
            self.launcher.launch("mg_load_guess", *fine.launch(), x=self.x,
                                 guess=self.interleaved, **fine.size())
            return True
        if x0.size != self.x.size:
            raise InputError("x0 device array must be a state from this solver")
        if x0 is not self.x:
            cl.enqueue_copy(q, self.x.data, x0.data)
        return False

    def _upload_f(self, f):
        """The right-hand side on the device (interleaved H×W×3)."""
        H, W = self.shape
        if isinstance(f, np.ndarray):
            _, _, f = check_inputs(np.zeros(self.shape, bool), None, f)
            f_dev = self.interleaved[:f.size]
            f_dev.set(f.ravel(), queue=self.ctx.queue)
            return f_dev
        if f.size != H * W * NCH:
            raise InputError(f"f must hold H*W*3 = {H * W * NCH} floats, got {f.size}")
        return f

    def _result(self, iters, vcycles, residual, converged, download, clamp):
        H, W = self.shape
        fine = self.levels[0]
        lo, hi = clamp if clamp is not None else (-np.inf, np.inf)
        u = None
        if download is not None:
            u = cla.empty(self.ctx.queue, (H, W, NCH), np.float32)
            self.launcher.launch("mg_unpack", *fine.launch(), x=self.x, out=u, **fine.size(),
                                 lo=lo, hi=hi)
        if download:
            u = u.get(queue=self.ctx.queue)
        return SolveResult(u, iters, vcycles, residual, converged, self.x)

    def new_state(self):
        """A fresh padded planar buffer usable as ``out`` / ``x0``."""
        return self.ctx.zeros(self.x.size, np.float32)


def solve(mask, values, f, x0=None, device=None, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER):
    """One-off solve of the discrete problem on an OpenCL device.

    Parameters
    ----------
    mask : (H, W) bool
        Dirichlet pixels.
    values : (H, W, 3) float32
        Dirichlet values.
    f : (H, W, 3) float32
        Laplacian on the free pixels.
    x0 : (H, W, 3) float32, optional
        Initial guess.
    device : optional
        Device specification for :func:`pvgcl.device.get_context`.

    Returns
    -------
    (H, W, 3) float32 ndarray
    """
    mask, values, f = check_inputs(mask, values, f)
    solver = MultigridSolver(device, mask.shape)
    solver.set_mask(mask, values)
    return solver.solve(f, x0=x0, tol=tol, max_iter=max_iter).u
