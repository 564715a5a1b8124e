"""Multigrid-preconditioned conjugate gradient on an OpenCL device.

The host code here only allocates buffers, uploads, launches the kernels of
``kernels/multigrid.cl`` and reads back a 16-byte control block after a
batch of iterations; all arithmetic, the CG dot products and the
convergence test run on the device.

Method (see ``kernels/multigrid.cl`` for the layout):

- unknowns: the free pixels, three channels solved together (planar float32,
  channel slowest), each channel its own CG with its own scalars;
- preconditioner: one symmetric V(1,1)-cycle: red-black Gauss-Seidel
  (pre red→black, post black→red), residual restricted by ``P^T`` (the
  transpose of cell-centred bilinear prolongation ``P``), 5-point operator
  re-discretised on each level with the Neumann border, a coarse cell
  Dirichlet if any child is, coarsest level (≤ ``COARSEST_SIDE``) relaxed
  by a fixed number of symmetric sweeps; the levels of at most
  ``TAIL_SIDE`` cells a side run their whole part of the cycle in one
  work-group (``mg_tail``), the larger ones as one kernel per operation;
- cold start (``x0=None``): nested iteration: the half-resolution problem
  (level 1 of the hierarchy, Dirichlet cells carrying their Dirichlet
  children's mean) is solved loosely by the same PCG from its pull-push
  guess and prolongated; measured to save 2-3 finest-level iterations for
  ~5 quarter-cost ones (pull-push alone saves ~1 over a zero guess);
- warm start (``x0``): optionally corrected first by 2 half-resolution PCG
  iterations on its restricted residual (a two-grid correction), which
  after an edit of ``f`` (a region added) cuts 5-6 finest-level
  iterations to 3-4 (more coarse iterations do not help: what is left is
  the fine-scale error at the region's border); after a curve edit it does
  not pay (the renderer then skips it);
- local change (``changed``, a box outside which ``f`` equals the one
  ``x0`` solves): after that correction the error is concentrated around
  the box, so a window around it is solved first, with the window's border
  held at the current values (Dirichlet), by a second solver of the full
  size reshaped to the window (no allocation, same kernel objects); then
  the whole grid is iterated from there, usually only for the V-cycle that
  confirms convergence.  The stop is decided on the whole grid, so the
  result is as accurate as without the window;
- dot products: every fine-level work-item stores its partial sums and
  maxima; a first kernel folds them into a few thousand (many work-groups),
  a single work-group finishes (and decides convergence);
- stop: when the V-cycle's estimate of the remaining error,
  ``max |M⁻¹ r|`` over pixels and channels, is ≤ ``tol``, or after
  ``max_iter`` iterations.  The estimate is computed on the device with the
  CG dot products.  The host enqueues as many iterations as the previous
  solve of the same kind ran V-cycles, reads the control block, then goes
  on one iteration per read; iterations enqueued past convergence return at
  once.  An iteration's launches come from kernel objects built once per
  level and parity with their arguments set (:meth:`MultigridSolver._iteration_plan`):
  setting arguments from Python per launch cost more than the launches.
  Measured on curve systems (256²–1024², cold and warm), the true max
  error is 1–4× the estimate in the range that matters (smooth error modes
  are underestimated by the V-cycle), so the default ``tol = 0.1/255``
  keeps the true error under the 0.5/255 target with a factor ≥ 1.25 to
  spare.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..device import get_context
from ..errors import InputError
from .reference import ISLAND_PIN_VALUE, check_inputs, pin_islands

try:
    import pyopencl as cl
    import pyopencl.array as cla
    import pyopencl.cltypes as cltypes
except Exception:  # pragma: no cover - device.get_context reports it
    cl = cla = cltypes = None

NCH = 3
#: Coarsening stops once both sides are at most this many cells.
COARSEST_SIDE = 16
#: Symmetric red-black sweeps on the coarsest level (fixed: keeps M linear).
COARSEST_SWEEPS = 24
#: Levels whose sides are all at most this many cells run their part of the
#: V-cycle in one work-group kernel (``mg_tail``): as separate kernels they
#: cost mostly launch overhead.  At most TAIL_LEVELS (4, kernels/multigrid.cl)
#: levels qualify (128 → 64 → 32 → 16).
TAIL_SIDE = 128
TAIL_LEVELS = 4
#: Default stop tolerance on the multigrid error estimate (colour units 0..1):
#: the 0.5/255 target over the measured worst ratio (4) of true error to
#: estimate, rounded down.
DEFAULT_TOL = 0.1 / 255
DEFAULT_MAX_ITER = 50
#: Iterations enqueued before the first look at the device's done flag, for
#: a first solve of each kind; later solves of the same kind enqueue as many
#: as the previous one ran V-cycles (its iterations + the one that found it
#: converged), so that a repeat solve needs one look.  An iteration enqueued
#: past convergence costs ~0.4 ms at 1024² on PoCL (its launches return at
#: once), less than a look that finds the solve unfinished.
FIRST_GUESS = {"cold": 7, "warm": 5, "coarse": 6, "coarse-level": 6, "coarse-correction": 3,
               "window": 2}
#: The nested-iteration cold start solves the half-resolution problem to
#: this error estimate (its own discretisation error near the curves is
#: larger), in at most this many iterations.
COARSE_GUESS_TOL = 2.0 / 255
COARSE_GUESS_MAX_ITER = 8
#: Half-resolution PCG iterations of the warm-start coarse correction, and
#: of the one before a window solve (which then fixes what is near the
#: change; measured: 1 leaves the same final iteration count in 8 of 9 edits).
WARM_CORRECTION_ITERATIONS, WINDOW_CORRECTION_ITERATIONS = 2, 1
#: Window solve after a local change of f (``solve(changed=...)``): the
#: changed box grown by WINDOW_MARGIN of the smaller image side (at least
#: WINDOW_MIN_MARGIN pixels) each way, its sides rounded up to WINDOW_ROUND;
#: used while it covers at most WINDOW_MAX_AREA of the image, and on images
#: of at least WINDOW_MIN_IMAGE pixels a side.  Measured after adding a
#: region to a 1024² curve system: once the half-resolution correction has
#: run, the error farther than 128 px from the changed box is ~0.1/255.
WINDOW_MARGIN, WINDOW_MIN_MARGIN, WINDOW_ROUND = 1 / 8, 64, 64
WINDOW_MAX_AREA, WINDOW_MIN_IMAGE = 0.5, 384
#: Iterations enqueued per later look at the flag.
BATCH = 1
#: Work-items per work-group of the 2-D kernels; the shape is chosen per
#: level so that narrow coarse levels do not leave most work-items idle.
WG_SIZE = 64
#: Pixels per work-item (explicit SIMD width, -DVW): CPU drivers only
#: vectorise reliably with explicit vector types; GPUs prefer short vectors.
CPU_VECTOR_WIDTH, GPU_VECTOR_WIDTH = 16, 4
#: Work-groups (of the reduction size) of the first stage of the CG dot
#: product reductions: 4 per compute unit, within these bounds.
REDUCE_GROUPS_MIN, REDUCE_GROUPS_MAX = 8, 64
#: Entries of the device blocks (must match kernels/multigrid.cl).
CG_SIZE, CG_ALPHA, CG_ERR = 16, 3, 9
CTL_SIZE, CTL_DONE, CTL_ITER, CTL_CONVERGED, CTL_VCYCLES = 4, 0, 1, 2, 3
NPART = 8
#: Argument positions re-set per solve in the planned iterations: the
#: solution buffer of mg_cg_direction, tol (then max_iter) of mg_cg_beta.
X_ARG, TOL_ARG = 4, 4

_KERNELS = ("mg_load_guess", "mg_scatter_dirichlet", "mg_init_residual", "mg_unpack", "mg_smooth_pre",
            "mg_residual", "mg_restrict", "mg_prolong_red", "mg_sweep", "mg_sweep_dot",
            "mg_coarsest", "mg_cg_direction", "mg_cg_update", "mg_cg_beta", "mg_cg_alpha",
            "mg_cg_finish", "mg_reduce_partials", "mg_pull", "mg_push", "mg_setup_sd",
            "mg_coarsen", "mg_restrict_f", "mg_tail")
RED, BLACK = 0, 1
#: Zero rows above and below each plane (PADT in the kernels).
PAD_ROWS = 1


def level_shapes(shape):
    """(H, W) of every level, finest first: halve (rounding up) to ``COARSEST_SIDE``.

    There are always at least two levels so that the finest level is a real
    V-cycle level.
    """
    shapes = [tuple(int(s) for s in shape)]
    while len(shapes) < 2 or max(shapes[-1]) > COARSEST_SIDE:
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return shapes


def coarsen_dirichlet(dirichlet):
    """Coarse Dirichlet mask: a cell is Dirichlet if any of its 2×2 children is.

    Host statement of the rule that ``mg_coarsen`` applies on the device
    (the tests compare the two).
    """
    h, w = dirichlet.shape
    padded = np.zeros((h + (h & 1), w + (w & 1)), dtype=bool)
    padded[:h, :w] = dirichlet
    return padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2).any(axis=(1, 3))


def free_over_degree(dirichlet, level):
    """The padded ``sd`` plane of a level: free/deg, 0 on Dirichlet and padding.

    Host statement of what ``mg_setup_sd`` computes on the device.
    """
    h, w = dirichlet.shape
    deg = np.full((h, w), 4.0, np.float32)
    deg[0, :] -= 1
    deg[-1, :] -= 1
    deg[:, 0] -= 1
    deg[:, -1] -= 1
    sd = np.zeros((h + 2 * PAD_ROWS, level.P), np.float32)
    with np.errstate(divide="ignore"):
        inner = np.where(dirichlet | (deg == 0), 0.0, 1.0 / deg)
    rows, cols = level.index()
    sd[rows, cols] = inner
    return sd.ravel()


def _roundup(n, m):
    return (n + m - 1) // m * m


@dataclass
class _Level:
    """One grid level: padded planar buffers (see kernels/multigrid.cl)."""

    H: int
    W: int
    vw: int
    sd: object = None        # float plane: free/deg, 0 on Dirichlet and padding
    r: object = None         # float, NCH planes: right-hand side of the level
    e: object = None         # float, NCH planes: correction
    e2: object = None        # float, NCH planes: half-sweep ping-pong
    w: object = None         # float plane: pull-push weights (coarse levels)
    dm: object = None        # uchar H*W: Dirichlet flags of the level
    wg: int = WG_SIZE        # work-items per work-group of the 2-D kernels

    @property
    def P(self):
        # left padding vw, then whole vectors, then at least one vector
        return self.vw + _roundup(self.W, self.vw) + self.vw

    @property
    def plane(self):
        return self.P * (self.H + 2 * PAD_ROWS)

    @property
    def dims(self):
        return np.int32(self.W), np.int32(self.H), np.int32(self.P)

    def launch(self, per_item=None):
        """(global, local) sizes of a kernel with ``per_item`` pixels per work-item along x
        (default the vector width) and one row per work-item."""
        items = -(-self.W // (per_item or self.vw))
        lx = min(self.wg, 1 << max(items - 1, 0).bit_length())
        ly = self.wg // lx
        return (_roundup(items, lx), _roundup(self.H, ly)), (lx, ly)

    def index(self):
        """(row slice, column slice) of the image inside a padded plane."""
        return slice(PAD_ROWS, self.H + PAD_ROWS), slice(self.vw, self.vw + self.W)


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
        self.shape = (H, W)
        q = self.ctx.queue
        dev = self.ctx.device
        if vector_width is None:
            vector_width = GPU_VECTOR_WIDTH if self.ctx.gpu_code_paths else CPU_VECTOR_WIDTH
        if vector_width not in (4, 8, 16):
            raise InputError(f"vector_width must be 4, 8 or 16, got {vector_width!r}")
        self.vw = int(vector_width)
        limit = self.ctx.max_work_group_size
        while True:
            self.red_wg = 1 << (int(min(256, limit)).bit_length() - 1)  # a power of two
            self.wg = min(WG_SIZE, self.red_wg)
            opts = (f"-DVW={self.vw}", f"-DRED_WG={self.red_wg}")
            prog = self.ctx.program("multigrid", opts, inline_vector_ops=inline_vector_ops)
            self.k = {name: cl.Kernel(prog, name) for name in _KERNELS}
            # a kernel may accept smaller work-groups than the device (GPU
            # register use): rebuild with the reduction size all accept
            limit = self.ctx.kernel_work_group_limit(self.k.values())
            if limit >= self.red_wg:
                break
        self._program = prog
        self._plans = {}
        self._kernel_objects = {}       # name -> kernel objects of the plans, reused
        self._kernel_use = {}           # name -> how many the current plans use
        self.capacity = self.shape      # the shape the buffers were allocated for

        self.levels = []
        for h, w in level_shapes(self.shape):
            lv = _Level(h, w, self.vw, wg=self.wg)
            lv.sd = self.ctx.zeros(lv.plane, np.float32)
            lv.r = self.ctx.zeros(NCH * lv.plane, np.float32)
            lv.e = self.ctx.zeros(NCH * lv.plane, np.float32)
            lv.e2 = self.ctx.zeros(NCH * lv.plane, np.float32)
            lv.w = self.ctx.zeros(lv.plane, np.float32)
            lv.dm = self.ctx.zeros(h * w, np.uint8)
            self.levels.append(lv)
        self._allocated_levels = list(self.levels)
        fine = self.levels[0]
        n = NCH * fine.plane
        # CG vectors of the levels PCG runs on (the finest, and level 1 for
        # the nested-iteration cold start): r ping-pongs with r2 and p with
        # itself (their kernels read neighbours).  Separate per level, as the
        # zero padding differs between layouts.
        self._own_x = self.x = self.ctx.zeros(n, np.float32)
        self._cg_vectors = {}
        for top in (0, 1):
            m = NCH * self.levels[top].plane
            self._cg_vectors[top] = (self.ctx.zeros(m, np.float32),
                                     [self.ctx.zeros(m, np.float32), self.ctx.zeros(m, np.float32)],
                                     self.ctx.zeros(m, np.float32))
        self.interleaved = cla.empty(q, H * W * NCH, np.float32)  # f / x0 upload
        # half-resolution problem of the nested-iteration cold start
        c1 = self.levels[1]
        self.xc = self.ctx.zeros(NCH * c1.plane, np.float32)
        self.fc = self.ctx.zeros(c1.H * c1.W * NCH, np.float32)
        self.values = self.dirichlet_index = None       # set_mask: per mask pixel
        (gx, gy), _ = fine.launch()
        self.ngroups = gx * gy          # work-items storing CG partials
        self.part = self.ctx.zeros(self.ngroups * NPART, np.float32)
        # first-stage reduction of the partials: red_items work-items, each
        # folding every red_items-th item (see mg_reduce_partials)
        cu = int(dev.max_compute_units)
        self.red_items = self.red_wg * int(min(max(4 * cu, REDUCE_GROUPS_MIN), REDUCE_GROUPS_MAX))
        self.part2 = self.ctx.zeros(self.red_items * NPART, np.float32)
        self.cg = self.ctx.zeros(CG_SIZE, np.float32)
        self.ctl = self.ctx.zeros(CTL_SIZE, np.int32)
        self._ctl_host = np.zeros(CTL_SIZE, np.int32)
        self.n_free = None
        self.pinned = False
        self._expected = dict(FIRST_GUESS)
        self._tol, self._max_iter = DEFAULT_TOL, DEFAULT_MAX_ITER   # set per solve
        self._mask = None               # the Dirichlet mask set (host), for windows
        self._window_solver = None      # (solver, state) for window solves, built on first use
        self._window_key = None         # (window, mask version) of the window solver's mask
        self._mask_version = 0
        self._observer = None           # observe_launches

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
        shapes = level_shapes((H, W))
        if len(shapes) < 3:
            raise InputError(f"shape {(H, W)} is too small to reshape to")
        self.levels = []
        for (h, w), old in zip(shapes, self._allocated_levels):
            lv = _Level(h, w, self.vw, wg=self.wg, sd=old.sd, r=old.r, e=old.e, e2=old.e2, w=old.w, dm=old.dm)
            for buf, size in ((lv.sd, lv.plane), (lv.w, lv.plane), (lv.r, NCH * lv.plane),
                              (lv.e, NCH * lv.plane), (lv.e2, NCH * lv.plane)):
                self.ctx.fill(buf[:size], 0)
            self.levels.append(lv)
        for top, (r2, p, qv) in self._cg_vectors.items():
            size = NCH * self.levels[top].plane
            for buf in (r2, *p, qv):
                self.ctx.fill(buf[:size], 0)
        self.ctx.fill(self.xc[:NCH * self.levels[1].plane], 0)
        self.shape = (H, W)
        (gx, gy), _ = self.levels[0].launch()
        self.ngroups = gx * gy
        self._plans.clear()
        self._kernel_use.clear()
        self.n_free = None

    # ------------------------------------------------------------------ mask
    def set_mask(self, mask, values):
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
        """
        mask = check_inputs(mask, None)[0]
        if mask.shape != self.shape:
            raise InputError(f"mask has shape {mask.shape}, solver was built for {self.shape}")
        index = np.flatnonzero(mask).astype(np.int32)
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
        self._mask = mask = mask if pinned else mask.copy()
        self._mask_version += 1
        self.levels[0].dm[:mask.size].set(mask.view(np.uint8).ravel(), queue=q, async_=True)
        for l, lv in enumerate(self.levels):
            if l > 0:
                a = self.levels[l - 1]
                self._launch("mg_coarsen", *lv.launch(1), a.dm.data, np.int32(a.W), np.int32(a.H),
                             lv.dm.data, np.int32(lv.W), np.int32(lv.H))
            self._launch("mg_setup_sd", *lv.launch(1), lv.dm.data, lv.sd.data, *lv.dims)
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
    def _launch(self, name, grid, local, *args):
        """Set the arguments of the shared kernel ``name`` and enqueue it."""
        kern = self.k[name]
        kern.set_args(*args)
        self._enqueue(name, kern, grid, local, args)

    def _enqueue(self, name, kern, grid, local, args):
        """Every launch goes through here (``args`` as set, for profilers)."""
        event = cl.enqueue_nd_range_kernel(self.ctx.queue, kern, grid, local)
        if self._observer is not None:
            self._observer(name, args, event)

    def observe_launches(self, observer):
        """Report every kernel launch of this solver to ``observer``.

        Parameters
        ----------
        observer : callable or None
            Called as ``observer(name, args, event)`` after each launch:
            the kernel's name, its arguments in the kernel's order (buffers
            as ``pyopencl.Buffer``) and the launch's ``pyopencl.Event``
            (with profiling information when the context's queue has
            profiling enabled).  ``None`` stops the reports.  Used by
            :mod:`pvgcl.benchmark` for per-kernel times and traffic.
        """
        self._observer = observer

    def _iteration_plan(self, top, parity):
        """The launches of a PCG iteration of this parity on level ``top``,
        each a kernel object of its own with its arguments set once: setting
        arguments from Python cost more than the launches of the small
        levels.  Per solve only the solution buffer (``mg_cg_direction``)
        and the stop criteria (``mg_cg_beta``) are re-set (:meth:`_iterate`)."""
        plan = self._plans.get((top, parity))
        if plan is None:
            plan = []

            def record(name, grid, local, *args):
                objects = self._kernel_objects.setdefault(name, [])
                used = self._kernel_use.get(name, 0)
                if used == len(objects):
                    objects.append(cl.Kernel(self._program, name))
                self._kernel_use[name] = used + 1
                kern = objects[used]
                kern.set_args(*args)
                plan.append((name, kern, grid, local, list(args)))

            x = self.xc if top == 1 else self._own_x
            self._vcycle_body(parity, top, x, record)
            self._plans[(top, parity)] = plan
        return plan

    def _vcycle_body(self, it, top, x, emit):
        """Emit (``emit(name, grid, local, *args)``) the kernels of PCG
        iteration ``it`` on level ``top`` (solution buffer ``x``): V-cycle on
        z, convergence test, update."""
        L = self.levels[top:]
        fine = L[0]
        ngroups = np.int32(np.prod(fine.launch()[0]))
        ctl = self.ctl.data
        r2, p, qv = self._cg_vectors[top]
        r_cur, r_next = (fine.r, r2) if it % 2 == 0 else (r2, fine.r)
        p_in, p_out = p[it % 2], p[(it + 1) % 2]
        # Down: restrict the residual left by pre-smoothing.
        a, b = L[0], L[1]
        emit("mg_residual", *a.launch(), a.e.data, a.e2.data, a.sd.data, *a.dims, ctl)
        emit("mg_restrict", *b.launch(self.vw // 2), a.e2.data, *a.dims,
             b.r.data, b.sd.data, *b.dims, ctl)
        self._coarse_cycle(L, emit)
        # Up: correct the red pixels, then half-sweeps black and red.
        emit("mg_prolong_red", *a.launch(), r_cur.data, b.e.data, a.e.data,
             a.sd.data, *a.dims, *b.dims, ctl)
        emit("mg_sweep", *a.launch(), r_cur.data, a.e.data, a.e2.data, a.sd.data,
             *a.dims, np.int32(BLACK), ctl)
        z = fine.e
        emit("mg_sweep_dot", *fine.launch(), r_cur.data, fine.e2.data, z.data,
             fine.sd.data, *fine.dims, self.part.data, ctl)
        part2, n2 = self._reduce(ngroups, NPART, emit)
        emit("mg_cg_beta", (self.red_wg,), (self.red_wg,), part2,
             n2, self.cg.data, ctl, np.float32(self._tol),
             np.int32(self._max_iter))
        emit("mg_cg_direction", *fine.launch(), z.data, p_in.data, p_out.data,
             qv.data, x.data, fine.sd.data, *fine.dims, self.cg.data,
             self.part.data, ctl)
        part2, n2 = self._reduce(ngroups, NCH, emit)
        emit("mg_cg_alpha", (self.red_wg,), (self.red_wg,), part2,
             n2, self.cg.data, ctl)
        emit("mg_cg_update", *fine.launch(), r_cur.data, qv.data,
             r_next.data, z.data, fine.sd.data, *fine.dims, self.cg.data, ctl)

    def _coarse_cycle(self, L, emit):
        """Emit the V-cycle below ``L[0]``: from the residual restricted
        into ``L[1].r`` to the correction in ``L[1].e`` (pre-smoothing and
        restriction down, the coarsest level, correction and post-smoothing
        up); the levels from the first of at most ``TAIL_SIDE`` cells on run
        in one ``mg_tail`` launch."""
        ctl = self.ctl.data
        k = next(l for l in range(1, len(L)) if max(L[l].H, L[l].W) <= TAIL_SIDE)
        for l in range(1, k):
            a, b = L[l], L[l + 1]
            emit("mg_smooth_pre", *a.launch(), a.r.data, a.e.data, a.sd.data,
                 *a.dims, ctl)
            emit("mg_residual", *a.launch(), a.e.data, a.e2.data, a.sd.data, *a.dims, ctl)
            emit("mg_restrict", *b.launch(self.vw // 2), a.e2.data, *a.dims,
                 b.r.data, b.sd.data, *b.dims, ctl)
        self._tail(L[k:], emit)
        for l in range(k - 1, 0, -1):
            a, b = L[l], L[l + 1]
            emit("mg_prolong_red", *a.launch(), a.r.data, b.e.data, a.e.data,
                 a.sd.data, *a.dims, *b.dims, ctl)
            emit("mg_sweep", *a.launch(), a.r.data, a.e.data, a.e2.data, a.sd.data,
                 *a.dims, np.int32(BLACK), ctl)
            emit("mg_sweep", *a.launch(), a.r.data, a.e2.data, a.e.data, a.sd.data,
                 *a.dims, np.int32(RED), ctl)

    def _tail(self, levels, emit):
        """Emit ``mg_tail`` on ``levels`` (at most TAIL_LEVELS, the last
        the coarsest); unused slots repeat the last level's buffers."""
        slots = [levels[min(i, len(levels) - 1)] for i in range(TAIL_LEVELS)]
        buffers = [buf.data for lv in slots for buf in (lv.r, lv.e, lv.e2, lv.sd)]
        sizes = [cltypes.make_int4(*(getattr(lv, a) for lv in slots)) for a in ("W", "H", "P")]
        emit("mg_tail", (self.red_wg,), (self.red_wg,), *buffers, *sizes,
             np.int32(len(levels)), np.int32(COARSEST_SWEEPS), self.ctl.data)

    def _reduce(self, n, nvalues, emit):
        """Emit the first reduction stage of the partials of ``n`` work-items;
        returns the (buffer, item count) the single-work-group stage reads."""
        if n <= self.red_items:
            return self.part.data, n
        emit("mg_reduce_partials", (self.red_items,), (self.red_wg,), self.part.data,
             n, np.int32(nvalues), self.part2.data, self.ctl.data)
        return self.part2.data, np.int32(self.red_items)

    def _read_ctl(self):
        cl.enqueue_copy(self.ctx.queue, self._ctl_host, self.ctl.data)
        return self._ctl_host

    def _pull_push(self, down_to=0):
        """Replace x on the free pixels by the pull-push fill of the Dirichlet
        values (or stop the push at level ``down_to``, leaving the filled
        colours of that level in its ``e``)."""
        L = self.levels
        for l in range(len(L) - 1):
            a, b = L[l], L[l + 1]
            c_a, w_a = (self.x, a.sd) if l == 0 else (a.e, a.w)
            self._launch("mg_pull", *b.launch(self.vw // 2), c_a.data, w_a.data, np.int32(l == 0),
                         *a.dims, b.e.data, b.w.data, *b.dims)
        for l in range(len(L) - 2, down_to - 1, -1):
            a, b = L[l], L[l + 1]
            c_a, w_a = (self.x, a.sd) if l == 0 else (a.e, a.w)
            self._launch("mg_push", *a.launch(), c_a.data, w_a.data, np.int32(l == 0),
                         *a.dims, b.e.data, *b.dims, np.int32(0))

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
        H, W = self.shape
        q = self.ctx.queue
        fine = self.levels[0]
        self._tol, self._max_iter = float(tol), int(max_iter)
        if isinstance(x0, SolveResult):
            x0 = x0.state
        if out is not None:
            if out.size != self._own_x.size or out.dtype != np.float32:
                raise InputError("out must be a padded planar float32 array from this solver")
            self.x = out
        else:
            self.x = self._own_x
        # Dirichlet values and initial guess into x.
        dims = fine.dims
        if x0 is None:
            self.ctx.fill(self.x, 0.0)
            merge = True
        elif isinstance(x0, np.ndarray):
            _, _, x0 = check_inputs(np.zeros(self.shape, bool), None, x0)
            self.interleaved[:x0.size].set(x0.ravel(), queue=q)
            self._launch("mg_load_guess", *fine.launch(), self.x.data, self.interleaved.data, *dims)
            merge = True
        else:
            if x0.size != self.x.size:
                raise InputError("x0 device array must be a state from this solver")
            if x0 is not self.x:
                cl.enqueue_copy(q, self.x.data, x0.data)
        if merge:
            n = np.int32(len(self._index_host))
            self._launch("mg_scatter_dirichlet", (_roundup(int(n), 256),), (256,), self.x.data,
                         self.dirichlet_index.data, self.values.data, n, *dims)
        if initial not in ("coarse", "pullpush", "zero"):
            raise InputError(f"initial must be 'coarse', 'pullpush' or 'zero', got {initial!r}")
        nested = x0 is None and initial == "coarse" and len(self.levels) > 2
        if x0 is None and (initial == "pullpush" or (initial == "coarse" and not nested)):
            self._pull_push()
        if self.n_free == 0:
            return self._result(0, 0, 0.0, True, download, clamp)
        # Right-hand side.
        if isinstance(f, np.ndarray):
            _, _, f = check_inputs(np.zeros(self.shape, bool), None, f)
            f_dev = self.interleaved[:f.size]
            f_dev.set(f.ravel(), queue=q)
        else:
            if f.size != H * W * NCH:
                raise InputError(f"f must hold H*W*3 = {H * W * NCH} floats, got {f.size}")
            f_dev = f
        kind = "cold" if x0 is None else "warm"
        window = self._window(changed) if x0 is not None and len(self.levels) > 2 else None
        coarse_iters = window_iters = 0
        if nested:
            coarse_iters = self._coarse_guess(f_dev)
            kind = "coarse"
        elif x0 is not None and (warm_correction or window) and len(self.levels) > 2:
            coarse_iters = self._coarse_correction(
                f_dev, WINDOW_CORRECTION_ITERATIONS if window else WARM_CORRECTION_ITERATIONS)
        if window is not None:
            window_iters = self._window_solve(f_dev, window)
            kind = "window"
        iters, ctl, err = self._iterate(0, self.x, f_dev, kind)
        res = self._result(iters, int(ctl[CTL_VCYCLES]), err, bool(ctl[CTL_CONVERGED]),
                           download, clamp)
        res.coarse_iterations = coarse_iters
        res.window_iterations, res.window = window_iters, window
        return res

    def _window(self, changed):
        """The window (y0, y1, x0, x1) to solve first for a change of f in
        the box ``changed``, or None (no box, a small image, or too large a
        window)."""
        if changed is None:
            return None
        H, W = self.shape
        if min(H, W) < WINDOW_MIN_IMAGE:
            return None
        try:
            y0, y1, x0, x1 = (int(v) for v in changed)
        except (TypeError, ValueError):
            raise InputError(f"changed must be (y0, y1, x0, x1), got {changed!r}") from None
        y0, x0, y1, x1 = max(y0, 0), max(x0, 0), min(y1, H), min(x1, W)
        if y1 <= y0 or x1 <= x0:
            return None
        margin = max(WINDOW_MIN_MARGIN, int(min(H, W) * WINDOW_MARGIN))

        def span(lo, hi, n):
            size = min(_roundup(hi - lo + 2 * margin, WINDOW_ROUND), n)
            start = min(max(lo - margin, 0), n - size)
            return start, start + size

        (Y0, Y1), (X0, X1) = span(y0, y1, H), span(x0, x1, W)
        if (Y1 - Y0) * (X1 - X0) > WINDOW_MAX_AREA * H * W:
            return None
        return Y0, Y1, X0, X1

    def _window_solve(self, f_dev, window):
        """Solve the window of x, its border inside the image held at the
        current values, by the window solver; returns its iterations."""
        Y0, Y1, X0, X1 = window
        H, W = self.shape
        shape = (Y1 - Y0, X1 - X0)
        if self._window_solver is None:                  # built once, full size
            ws = MultigridSolver(self.ctx, self.shape, vector_width=self.vw)
            self._window_solver = ws, ws.new_state()
        ws, state = self._window_solver
        relaid = ws.shape != shape
        ws.reshape(shape)
        # Repeated edits of one region (a slider) keep the window: then its
        # mask, layout and plans stand.
        if relaid or self._window_key != (window, self._mask_version):
            mask = self._mask[Y0:Y1, X0:X1].copy()
            mask[0] |= Y0 > 0
            mask[-1] |= Y1 < H
            mask[:, 0] |= X0 > 0
            mask[:, -1] |= X1 < W
            ws.set_mask(mask, None)
            self._window_key = (window, self._mask_version)
        for top in (0, 1):                               # while the device corrects
            for parity in (0, 1):
                ws._iteration_plan(top, parity)
        q = self.ctx.queue
        a, b = self.levels[0], ws.levels[0]
        if relaid:
            self.ctx.fill(state[:NCH * b.plane], 0)      # the padding of the new layout
        main = dict(origin=((a.vw + X0) * 4, Y0 + PAD_ROWS, 0), pitches=(a.P * 4, a.plane * 4))
        win = dict(origin=(b.vw * 4, PAD_ROWS, 0), pitches=(b.P * 4, b.plane * 4))
        region = (shape[1] * 4, shape[0], NCH)
        cl.enqueue_copy(q, state.data, self.x.data, src_origin=main["origin"],
                        dst_origin=win["origin"], region=region, src_pitches=main["pitches"],
                        dst_pitches=win["pitches"])
        fw = ws.interleaved[:shape[0] * shape[1] * NCH]
        cl.enqueue_copy(q, fw.data, f_dev.data, src_origin=(X0 * NCH * 4, Y0, 0),
                        dst_origin=(0, 0, 0), region=(shape[1] * NCH * 4, shape[0], 1),
                        src_pitches=(W * NCH * 4, 0), dst_pitches=(shape[1] * NCH * 4, 0))
        res = ws.solve(fw, x0=state, out=state, tol=self._tol, max_iter=self._max_iter,
                       download=None, merge=False)
        cl.enqueue_copy(q, self.x.data, state.data, src_origin=win["origin"],
                        dst_origin=main["origin"], region=region, src_pitches=win["pitches"],
                        dst_pitches=main["pitches"])
        return res.iterations

    def _iterate(self, top, x, f_dev, kind, init=True, fixed=False):
        """PCG on level ``top`` from the guess in ``x`` with right-hand side
        ``f_dev`` (interleaved, that level's size) to self._tol / _max_iter;
        with ``init=False`` the initial residual is already in that level's r.
        With ``fixed`` (a fixed number of iterations, ``tol`` 0) exactly
        ``_max_iter`` iterations are enqueued, without the V-cycle after the
        last one that would only find ``iter == max_iter``, and the host does
        not wait for them: it returns ``(_max_iter, None, None)``."""
        q = self.ctx.queue
        lv = self.levels[top]
        dims = lv.dims
        self.ctx.fill(self.cg, 0.0)
        self.ctx.fill(self.ctl, 0)
        if init:
            self._launch("mg_init_residual", *lv.launch(), x.data, f_dev.data, lv.sd.data,
                         lv.r.data, *dims)
        self._launch("mg_smooth_pre", *lv.launch(), lv.r.data, lv.e.data, lv.sd.data, *dims,
                     self.ctl.data)
        # Enqueue iterations; the device stops itself, we look every batch.
        it = 0
        batch = min(self._expected.get(kind, 1), self._max_iter + 1)
        if fixed:
            batch = max(self._max_iter, 1)
        plans = [self._iteration_plan(top, parity) for parity in (0, 1)]
        for plan in plans:
            for name, kern, _, _, args in plan:
                if name == "mg_cg_direction":
                    kern.set_arg(X_ARG, x.data)
                    args[X_ARG] = x.data
                elif name == "mg_cg_beta":
                    stop = np.float32(self._tol), np.int32(self._max_iter)
                    kern.set_arg(TOL_ARG, stop[0])
                    kern.set_arg(TOL_ARG + 1, stop[1])
                    args[TOL_ARG:TOL_ARG + 2] = stop
        while True:
            for _ in range(batch):
                for name, kern, grid, local, args in plans[it % 2]:
                    self._enqueue(name, kern, grid, local, args)
                it += 1
            if fixed:
                break
            ctl = self._read_ctl()
            if ctl[CTL_DONE] or it > self._max_iter + 1:
                break
            batch = BATCH
        # The last x update is deferred into mg_cg_direction; apply it (the
        # kernel picks the direction buffer by the iteration count).
        p = self._cg_vectors[top][1]
        self._launch("mg_cg_finish", *lv.launch(), x.data, p[0].data, p[1].data, *dims,
                     self.cg.data, self.ctl.data)
        if fixed:
            return self._max_iter, None, None
        iters = int(ctl[CTL_ITER])
        self._expected[kind] = max(int(ctl[CTL_VCYCLES]), 1)
        err = np.empty(CG_SIZE, np.float32)
        cl.enqueue_copy(q, err, self.cg.data)
        return iters, ctl.copy(), float(err[CG_ERR:CG_ERR + NCH].max())

    def _coarse_guess(self, f_dev):
        """Cold-start guess by nested iteration: solve the level-1 problem (its
        Dirichlet cells carry the mean of their Dirichlet children, f is
        restricted as 4 × the children's mean) loosely, from its pull-push
        guess, and prolongate it onto the free pixels of x."""
        L = self.levels
        a, b = L[0], L[1]
        self._pull_push(down_to=1)
        cl.enqueue_copy(self.ctx.queue, self.xc.data, b.e.data)
        self._launch("mg_restrict_f", *b.launch(1), f_dev.data, np.int32(a.W), np.int32(a.H),
                     self.fc.data, np.int32(b.W), np.int32(b.H))
        tol, max_iter = self._tol, self._max_iter
        self._tol, self._max_iter = COARSE_GUESS_TOL, COARSE_GUESS_MAX_ITER
        try:
            iters = self._iterate(1, self.xc, self.fc, "coarse-level")[0]
        finally:
            self._tol, self._max_iter = tol, max_iter
        self._launch("mg_push", *a.launch(), self.x.data, a.sd.data, np.int32(1), *a.dims,
                     self.xc.data, *b.dims, np.int32(0))
        return iters

    def _coarse_correction(self, f_dev, iterations=None):
        """Warm-start improvement: the residual of the guess in x, restricted,
        solved on level 1 by a few PCG iterations, prolongated and added on
        the free pixels (a two-grid correction with an accurate coarse solve:
        the error an edit leaves is mostly smooth)."""
        L = self.levels
        a, b = L[0], L[1]
        self.ctx.fill(self.ctl, 0)
        self._launch("mg_init_residual", *a.launch(), self.x.data, f_dev.data, a.sd.data,
                     a.r.data, *a.dims)
        self._launch("mg_restrict", *b.launch(self.vw // 2), a.r.data, *a.dims, b.r.data,
                     b.sd.data, *b.dims, self.ctl.data)
        self.ctx.fill(self.xc, 0.0)
        tol, max_iter = self._tol, self._max_iter
        self._tol, self._max_iter = 0.0, iterations or WARM_CORRECTION_ITERATIONS
        try:
            iters = self._iterate(1, self.xc, None, "coarse-correction", init=False,
                                  fixed=True)[0]
        finally:
            self._tol, self._max_iter = tol, max_iter
        self._launch("mg_push", *a.launch(), self.x.data, a.sd.data, np.int32(1), *a.dims,
                     self.xc.data, *b.dims, np.int32(1))
        return iters

    def _result(self, iters, vcycles, residual, converged, download, clamp):
        H, W = self.shape
        fine = self.levels[0]
        lo, hi = clamp if clamp is not None else (-np.inf, np.inf)
        u = None
        if download is not None:
            u = cla.empty(self.ctx.queue, (H, W, NCH), np.float32)
            self._launch("mg_unpack", *fine.launch(), self.x.data, u.data, *fine.dims,
                         np.float32(lo), np.float32(hi))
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
