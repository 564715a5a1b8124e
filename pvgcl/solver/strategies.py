"""How a solve starts: the guess PCG iterates from, chosen from the update.

- cold (no previous solution): nested iteration (:class:`NestedStart`): the
  half-resolution problem (level 1, Dirichlet cells carrying their Dirichlet
  children's mean) is solved loosely by the same PCG from its pull-push
  guess and prolongated; or the pull-push fill of the Dirichlet values
  (:class:`PullPushStart`), or zero (:class:`ZeroStart`);
- warm (a previous solution ``x0``): optionally corrected by a few
  half-resolution PCG iterations on its restricted residual, a two-grid
  correction (:class:`WarmStart`);
- a local change of ``f`` (a box outside which ``f`` equals the one ``x0``
  solves, :class:`WindowStart`): after that correction the error is
  concentrated around the box, so a window around it is solved first, its
  border held at the current values (Dirichlet), by a second solver of the
  full size reshaped to the window; then the whole grid is iterated from
  there.  The stop is decided on the whole grid, so the result is as
  accurate as without the window.

Each strategy keeps its own :class:`~.pcg.Expectation` of the iterations
its solves take.  See ``docs/performance.md`` for the measurements behind
the constants.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .contract import FLOAT_BYTES, NCH
from .hierarchy import pull_push, roundup
from .pcg import Expectation, Stop

try:
    import pyopencl as cl
except Exception:  # pragma: no cover - device.get_context reports it
    cl = None

#: The nested-iteration cold start solves the half-resolution problem to
#: this error estimate (its own discretisation error near the curves is
#: larger), in at most this many iterations.
COARSE_GUESS_TOL = 2.0 / 255
COARSE_GUESS_MAX_ITER = 8
#: Half-resolution PCG iterations of the warm-start coarse correction, and
#: of the one before a window solve (which then fixes what is near the change).
WARM_CORRECTION_ITERATIONS, WINDOW_CORRECTION_ITERATIONS = 2, 1
#: Window solve after a local change of f: the changed box grown by
#: WINDOW_MARGIN of the smaller image side (at least WINDOW_MIN_MARGIN
#: pixels) each way, its sides rounded up to WINDOW_ROUND; used while it
#: covers at most WINDOW_MAX_AREA of the image, and on images of at least
#: WINDOW_MIN_IMAGE pixels a side.
WINDOW_MARGIN, WINDOW_MIN_MARGIN, WINDOW_ROUND = 1 / 8, 64, 64
WINDOW_MAX_AREA, WINDOW_MIN_IMAGE = 0.5, 384
#: Iterations enqueued before the first look at the done flag, per strategy
#: (see :class:`~.pcg.Expectation`).
FIRST_COLD, FIRST_WARM, FIRST_NESTED, FIRST_NESTED_LEVEL, FIRST_WINDOW = 7, 5, 6, 6, 2


@dataclass
class Preparation:
    """What a strategy did before the fine-level PCG."""

    coarse_iterations: int = 0
    window_iterations: int = 0
    window: tuple = None


class ZeroStart:
    """Cold start from zero on the free pixels."""

    def __init__(self, expect: Expectation):
        self.expect = expect

    def guess(self, solver):
        """Change the guess in ``solver.x`` before ``f`` is uploaded."""

    def prepare(self, solver, f_dev, stop) -> Preparation:
        """Improve the guess with the right-hand side ``f_dev`` at hand."""
        return Preparation()


class PullPushStart(ZeroStart):
    """Cold start from the pull-push fill of the Dirichlet values."""

    def guess(self, solver):
        pull_push(solver.launcher, solver.levels, solver.x)


class NestedStart(ZeroStart):
    """Cold start by nested iteration: the level-1 problem (its Dirichlet
    cells carry the mean of their Dirichlet children, f restricted as 4 ×
    the children's mean) solved loosely from its pull-push guess, and
    prolongated onto the free pixels of x."""

    def __init__(self, expect: Expectation, level_expect: Expectation):
        super().__init__(expect)
        self.level_expect = level_expect

    def prepare(self, solver, f_dev, stop) -> Preparation:
        a, b = solver.levels[0], solver.levels[1]
        launch = solver.launcher.launch
        pull_push(solver.launcher, solver.levels, solver.x, down_to=1)
        cl.enqueue_copy(solver.ctx.queue, solver.xc.data, b.e.data)
        launch("mg_restrict_f", *b.launch(1), f=f_dev, **a.size(pitch=False), fc=solver.fc,
               **b.size("c", pitch=False))
        out = solver.pcg.run(1, solver.xc, solver.fc,
                             Stop(COARSE_GUESS_TOL, COARSE_GUESS_MAX_ITER), self.level_expect)
        launch("mg_push", *a.launch(), c_a=solver.x, w_a=a.sd, finest=1, **a.size(),
               c_b=solver.xc, **b.size("c"), add=0)
        return Preparation(coarse_iterations=out.iterations)


def coarse_correction(solver, f_dev, iterations) -> int:
    """Improve the guess in ``solver.x``: its residual, restricted, solved on
    level 1 by ``iterations`` PCG iterations, prolongated and added on the
    free pixels (a two-grid correction with an accurate coarse solve: the
    error an edit leaves is mostly smooth)."""
    a, b = solver.levels[0], solver.levels[1]
    launch, ctl = solver.launcher.launch, solver.pcg.ctl
    solver.ctx.fill(ctl, 0)
    launch("mg_init_residual", *a.launch(), x=solver.x, f=f_dev, sd=a.sd, r=a.r, **a.size())
    launch("mg_restrict", *b.launch(a.vw // 2), s=a.r, **a.size(), rc=b.r, sdc=b.sd,
           **b.size("c"), ctl=ctl)
    solver.ctx.fill(solver.xc, 0.0)
    out = solver.pcg.run(1, solver.xc, None, Stop(0.0, iterations, fixed=True))
    launch("mg_push", *a.launch(), c_a=solver.x, w_a=a.sd, finest=1, **a.size(), c_b=solver.xc,
           **b.size("c"), add=1)
    return out.iterations


class WarmStart(ZeroStart):
    """Warm start from ``x0``, first corrected by ``iterations``
    half-resolution PCG iterations (none: ``x0`` as it is)."""

    def __init__(self, expect: Expectation, iterations: int):
        super().__init__(expect)
        self.iterations = iterations

    def prepare(self, solver, f_dev, stop) -> Preparation:
        if not self.iterations:
            return Preparation()
        return Preparation(coarse_iterations=coarse_correction(solver, f_dev, self.iterations))


def window_box(changed, shape):
    """The window (y0, y1, x0, x1) to solve first for a change of f in the
    box ``changed`` of an image of ``shape``, or None (no box, a small image,
    or too large a window)."""
    if changed is None:
        return None
    H, W = shape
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
        size = min(roundup(hi - lo + 2 * margin, WINDOW_ROUND), n)
        start = min(max(lo - margin, 0), n - size)
        return start, start + size

    (Y0, Y1), (X0, X1) = span(y0, y1, H), span(x0, x1, W)
    if (Y1 - Y0) * (X1 - X0) > WINDOW_MAX_AREA * H * W:
        return None
    return Y0, Y1, X0, X1


class WindowStart(ZeroStart):
    """Warm start after a local change of f: the correction, then the window
    ``box`` solved by a second solver (``make_solver()``, full size, built
    on first use and reshaped to each window)."""

    def __init__(self, expect: Expectation, make_solver):
        super().__init__(expect)
        self.make_solver = make_solver
        self.box = None
        self._solver = self._state = None
        self._key = None        # (window, mask version) of the window solver's mask

    def prepare(self, solver, f_dev, stop) -> Preparation:
        coarse = coarse_correction(solver, f_dev, WINDOW_CORRECTION_ITERATIONS)
        return Preparation(coarse, self._solve(solver, f_dev, stop), self.box)

    def _solve(self, solver, f_dev, stop) -> int:
        """Solve the window of x, its border inside the image held at the
        current values; returns the window's iterations."""
        Y0, Y1, X0, X1 = self.box
        H, W = solver.shape
        shape = (Y1 - Y0, X1 - X0)
        if self._solver is None:
            self._solver = self.make_solver()
            self._state = self._solver.new_state()
        ws, state = self._solver, self._state
        relaid = ws.shape != shape
        ws.reshape(shape)
        # Repeated edits of one region (a slider) keep the window: then its
        # mask, layout and plans stand.
        if relaid or self._key != (self.box, solver.mask_version):
            mask = solver.host_mask[Y0:Y1, X0:X1].copy()
            mask[0] |= Y0 > 0
            mask[-1] |= Y1 < H
            mask[:, 0] |= X0 > 0
            mask[:, -1] |= X1 < W
            ws.set_mask(mask, None)
            self._key = (self.box, solver.mask_version)
        ws.record_plans()                  # while the device corrects
        q = solver.ctx.queue
        a, b = solver.levels[0], ws.levels[0]
        if relaid:
            solver.ctx.fill(state[:NCH * b.plane], 0)      # the padding of the new layout
        main, win = a.rect(X0, Y0), b.rect()
        region = (shape[1] * FLOAT_BYTES, shape[0], NCH)
        cl.enqueue_copy(q, state.data, solver.x.data, src_origin=main["origin"],
                        dst_origin=win["origin"], region=region, src_pitches=main["pitches"],
                        dst_pitches=win["pitches"])
        fw = ws.interleaved[:shape[0] * shape[1] * NCH]
        row = NCH * FLOAT_BYTES      # bytes per pixel of the interleaved f
        cl.enqueue_copy(q, fw.data, f_dev.data, src_origin=(X0 * row, Y0, 0),
                        dst_origin=(0, 0, 0), region=(shape[1] * row, shape[0], 1),
                        src_pitches=(W * row, 0), dst_pitches=(shape[1] * row, 0))
        res = ws.solve(fw, x0=state, out=state, tol=stop.tol, max_iter=stop.max_iter,
                       download=None, merge=False)
        cl.enqueue_copy(q, solver.x.data, state.data, src_origin=win["origin"],
                        dst_origin=main["origin"], region=region, src_pitches=win["pitches"],
                        dst_pitches=main["pitches"])
        return res.iterations


class Strategies:
    """The strategies of one solver, each with its own expectation."""

    def __init__(self, make_window_solver):
        cold = Expectation(FIRST_COLD)
        warm = Expectation(FIRST_WARM)
        self.zero, self.pullpush = ZeroStart(cold), PullPushStart(cold)
        self.nested = NestedStart(Expectation(FIRST_NESTED), Expectation(FIRST_NESTED_LEVEL))
        self.corrected = WarmStart(warm, WARM_CORRECTION_ITERATIONS)
        self.plain_warm = WarmStart(warm, 0)
        self.window = WindowStart(Expectation(FIRST_WINDOW), make_window_solver)
        #: the cold starts by the name ``solve(initial=...)`` takes
        self.cold = {"coarse": self.nested, "pullpush": self.pullpush, "zero": self.zero}

    def choose(self, warm, initial, correction, box, deep):
        """The strategy of a solve: ``warm`` (an ``x0`` given), the cold
        start named ``initial``, whether to correct a warm start, the window
        ``box`` of a local change (or None); ``deep``: the hierarchy has
        more than two levels (a level 1 to solve on)."""
        if not warm:
            start = self.cold[initial]
            return self.pullpush if start is self.nested and not deep else start
        if box is not None and deep:
            self.window.box = box
            return self.window
        return self.corrected if correction and deep else self.plain_warm
