"""Preconditioned conjugate gradient on the device, V-cycle preconditioner.

Three channels are solved together, each its own CG with its own scalars.
Every fine-level work-item stores its partial dot products and maxima; a
first kernel folds them into a few thousand (many work-groups), a single
work-group finishes and decides convergence, into the control block.

The stop: when the V-cycle's estimate of the remaining error, ``max |M⁻¹ r|``
over pixels and channels, is ≤ ``tol``, or after ``max_iter`` iterations.
The host enqueues as many iterations as the previous solve of the same
strategy ran V-cycles (:class:`Expectation`), reads the control block, then
goes on one iteration per read; iterations enqueued past convergence return
at once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contract import (BLACK, CG_ERR, CG_SIZE, CTL_CONVERGED, CTL_DONE, CTL_ITER, CTL_SIZE,
                       CTL_VCYCLES, NCH, NPART)
from .hierarchy import coarse_cycle, restrict_residual

try:
    import pyopencl as cl
except Exception:  # pragma: no cover - device.get_context reports it
    cl = None

#: Iterations enqueued per later look at the done flag.
BATCH = 1
#: Work-groups (of the reduction size) of the first stage of the CG dot
#: product reductions: 4 per compute unit, within these bounds.
REDUCE_GROUPS_MIN, REDUCE_GROUPS_MAX = 8, 64


@dataclass
class Stop:
    """When PCG stops: error estimate ≤ ``tol`` or ``max_iter`` iterations;
    ``fixed``: exactly ``max_iter`` iterations, without waiting for them."""

    tol: float
    max_iter: int
    fixed: bool = False


class Expectation:
    """How many iterations to enqueue before the first look at the done
    flag: ``first`` for a first solve, then as many as the previous solve
    of the same strategy ran V-cycles (its iterations + the one that found
    it converged), so that a repeat solve needs one look.  An iteration
    enqueued past convergence costs ~0.4 ms at 1024² on PoCL (its launches
    return at once), less than a look that finds the solve unfinished."""

    def __init__(self, first: int):
        self.value = int(first)


@dataclass
class Outcome:
    """What a PCG run reports: ``iterations``, ``vcycles``, ``converged`` and
    the final error estimate ``residual``; the last three None for a
    ``fixed`` run, whose end the host does not wait for."""

    iterations: int
    vcycles: int = None
    converged: bool = None
    residual: float = None


class PCG:
    """The PCG state of one solver: CG vectors, scalars, control block, plans.

    PCG runs on the finest level (``top`` 0) and, for the nested-iteration
    cold start and the warm-start correction, on level 1.
    """

    def __init__(self, ctx, launcher, levels, reduce_wg):
        self.ctx = ctx
        self.launcher = launcher
        self.reduce_wg = reduce_wg
        # r ping-pongs with r2 and p with itself (their kernels read
        # neighbours); separate per level, as the zero padding differs
        # between layouts.
        self.vectors = {}
        for top in (0, 1):
            m = NCH * levels[top].plane
            self.vectors[top] = (ctx.zeros(m, np.float32),
                                 [ctx.zeros(m, np.float32), ctx.zeros(m, np.float32)],
                                 ctx.zeros(m, np.float32))
        (gx, gy), _ = levels[0].launch()
        self.part = ctx.zeros(gx * gy * NPART, np.float32)
        # first-stage reduction of the partials: red_items work-items, each
        # folding every red_items-th item (see mg_reduce_partials)
        cu = int(ctx.device.max_compute_units)
        self._red_items = reduce_wg * int(min(max(4 * cu, REDUCE_GROUPS_MIN), REDUCE_GROUPS_MAX))
        self.part2 = ctx.zeros(self._red_items * NPART, np.float32)
        self.cg = ctx.zeros(CG_SIZE, np.float32)
        self.ctl = ctx.zeros(CTL_SIZE, np.int32)
        self._ctl_host = np.zeros(CTL_SIZE, np.int32)
        self.levels = levels
        self._plans = {}

    @property
    def red_items(self) -> int:
        """Work-items of the first reduction stage (none when the fine level
        has no more work-items than this)."""
        return self._red_items

    @red_items.setter
    def red_items(self, n):
        self._red_items = int(n)
        self.relayout(self.levels)

    def relayout(self, levels):
        """Use the levels of a new layout: the plans are recorded anew."""
        self.levels = levels
        self._plans.clear()
        self.launcher.forget_plans()

    def zero_vectors(self):
        """Zero the used part of the CG vectors (their padding must be 0)."""
        for top, (r2, p, q) in self.vectors.items():
            size = NCH * self.levels[top].plane
            for buf in (r2, *p, q):
                self.ctx.fill(buf[:size], 0)

    def plan(self, top, parity, x):
        """The recorded launches of a PCG iteration of this parity on level
        ``top``, solution buffer ``x`` (re-set per run, :meth:`run`)."""
        plan = self._plans.get((top, parity))
        if plan is None:
            plan = []

            def record(name, grid, local, **args):
                plan.append(self.launcher.record(name, grid, local, **args))

            self._iteration(parity, top, x, record)
            self._plans[(top, parity)] = plan
        return plan

    def _iteration(self, it, top, x, emit):
        """Emit PCG iteration ``it`` on level ``top``: V-cycle on z (its
        pre-smoothing was fused into the previous update), convergence
        test, update."""
        L = self.levels[top:]
        fine, coarse = L[0], L[1]
        ctl, cg = self.ctl, self.cg
        ngroups = int(np.prod(fine.launch()[0]))
        r2, p, q = self.vectors[top]
        r_cur, r_next = (fine.r, r2) if it % 2 == 0 else (r2, fine.r)
        p_in, p_out = p[it % 2], p[(it + 1) % 2]
        size = fine.size()
        restrict_residual(emit, fine, coarse, ctl)
        coarse_cycle(L, emit, ctl, self.reduce_wg)
        emit("mg_prolong_red", *fine.launch(), r=r_cur, ec=coarse.e, e=fine.e, sd=fine.sd,
             **size, **coarse.size("c"), ctl=ctl)
        emit("mg_sweep", *fine.launch(), r=r_cur, e_in=fine.e, e_out=fine.e2, sd=fine.sd,
             **size, colour=BLACK, ctl=ctl)
        z = fine.e
        emit("mg_sweep_dot", *fine.launch(), r=r_cur, e_in=fine.e2, e_out=z, sd=fine.sd,
             **size, part=self.part, ctl=ctl)
        part, n = self._reduce(ngroups, NPART, emit)
        one_group = (self.reduce_wg,), (self.reduce_wg,)
        emit("mg_cg_beta", *one_group, part=part, ngroups=n, cg=cg, ctl=ctl, tol=0.0,
             max_iter=0)
        emit("mg_cg_direction", *fine.launch(), z=z, p_in=p_in, p_out=p_out, q=q, x=x,
             sd=fine.sd, **size, cg=cg, part=self.part, ctl=ctl)
        part, n = self._reduce(ngroups, NCH, emit)
        emit("mg_cg_alpha", *one_group, part=part, ngroups=n, cg=cg, ctl=ctl)
        emit("mg_cg_update", *fine.launch(), r_in=r_cur, q=q, r_out=r_next, z=z, sd=fine.sd,
             **size, cg=cg, ctl=ctl)

    def _reduce(self, n, nvalues, emit):
        """Emit the first reduction stage of the partials of ``n`` work-items;
        returns the (buffer, item count) the single-work-group stage reads."""
        if n <= self._red_items:
            return self.part, n
        emit("mg_reduce_partials", (self._red_items,), (self.reduce_wg,), part=self.part, n=n,
             nvalues=nvalues, part2=self.part2, ctl=self.ctl)
        return self.part2, self._red_items

    def run(self, top, x, f, stop: Stop, expect: Expectation = None) -> Outcome:
        """PCG on level ``top`` from the guess in ``x`` with right-hand side
        ``f`` (interleaved, that level's size); ``f=None``: the initial
        residual is in that level's ``r`` already."""
        lv = self.levels[top]
        launch = self.launcher.launch
        self.ctx.fill(self.cg, 0.0)
        self.ctx.fill(self.ctl, 0)
        if f is not None:
            launch("mg_init_residual", *lv.launch(), x=x, f=f, sd=lv.sd, r=lv.r, **lv.size())
        launch("mg_smooth_pre", *lv.launch(), r=lv.r, e=lv.e, sd=lv.sd, **lv.size(),
               ctl=self.ctl)
        plans = [self.plan(top, parity, x) for parity in (0, 1)]
        for plan in plans:
            for step in plan:
                if step.name == "mg_cg_direction":
                    step.set(x=x)
                elif step.name == "mg_cg_beta":
                    step.set(tol=stop.tol, max_iter=stop.max_iter)
        batch = max(stop.max_iter, 1) if stop.fixed else min(expect.value, stop.max_iter + 1)
        it = 0
        while True:
            for _ in range(batch):
                for step in plans[it % 2]:
                    self.launcher.enqueue(step)
                it += 1
            if stop.fixed:
                break
            ctl = self._read_ctl()
            if ctl[CTL_DONE] or it > stop.max_iter + 1:
                break
            batch = BATCH
        # The last x update is deferred into mg_cg_direction; apply it (the
        # kernel picks the direction buffer by the iteration count).
        p = self.vectors[top][1]
        launch("mg_cg_finish", *lv.launch(), x=x, p0=p[0], p1=p[1], **lv.size(), cg=self.cg,
               ctl=self.ctl)
        if stop.fixed:
            return Outcome(stop.max_iter)
        vcycles = int(ctl[CTL_VCYCLES])
        expect.value = max(vcycles, 1)
        err = np.empty(CG_SIZE, np.float32)
        cl.enqueue_copy(self.ctx.queue, err, self.cg.data)
        return Outcome(int(ctl[CTL_ITER]), vcycles, bool(ctl[CTL_CONVERGED]),
                       float(err[CG_ERR:CG_ERR + NCH].max()))

    def _read_ctl(self):
        cl.enqueue_copy(self.ctx.queue, self._ctl_host, self.ctl.data)
        return self._ctl_host
