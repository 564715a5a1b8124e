"""Idle solvers kept for reuse, per device context and grid shape.

A :class:`~pvgcl.solver.MultigridSolver` owns ~170 bytes of device memory
per pixel; allocating and zeroing it, and building its per-iteration kernel
objects, costs more than a solve (~90 ms at 1024² on a 2-core PoCL device).
Renderers take their solvers from :data:`default_pool` and give them back
when they are closed or collected, so rendering PVG after PVG of one size
(a dataset run, a batch of edits) pays that once.  A solver handed out again
keeps nothing of its last user but buffers: every user starts with
:meth:`~pvgcl.solver.MultigridSolver.set_mask`.
"""
from __future__ import annotations

import threading
from collections import OrderedDict

from .multigrid import MultigridSolver

#: Idle solvers kept at most, all shapes together (the least recently
#: returned goes first).
MAX_IDLE = 4


class SolverPool:
    """A bounded store of idle solvers, safe to share between threads."""

    def __init__(self, max_idle: int = MAX_IDLE):
        self.max_idle = int(max_idle)
        self._idle: OrderedDict = OrderedDict()   # id -> (key, solver)
        self._lock = threading.Lock()

    @staticmethod
    def _key(ctx, shape):
        return id(ctx), tuple(int(s) for s in shape)

    def take(self, ctx, shape) -> MultigridSolver:
        """An idle solver for ``ctx`` and ``shape``, or a new one."""
        key = self._key(ctx, shape)
        with self._lock:
            for ident, (k, solver) in reversed(self._idle.items()):
                if k == key:
                    del self._idle[ident]
                    return solver
        return MultigridSolver(ctx, shape)

    def give(self, solver: MultigridSolver) -> None:
        """Keep ``solver`` for a later :meth:`take` (dropping the oldest idle
        one beyond ``max_idle``)."""
        with self._lock:
            self._idle[id(solver)] = (self._key(solver.ctx, solver.shape), solver)
            while len(self._idle) > self.max_idle:
                self._idle.popitem(last=False)

    def clear(self) -> None:
        """Drop every idle solver (their device memory is freed)."""
        with self._lock:
            self._idle.clear()

    def __len__(self):
        return len(self._idle)


#: The pool renderers use.
default_pool = SolverPool()
