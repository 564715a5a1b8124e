"""Kernel launches of the solver: bound by name, recorded into plans, observed.

A PCG iteration launches some 30 kernels, most on small levels, where
setting arguments from Python costs more than the launch.  So an iteration's
launches are recorded once into a plan (:meth:`Launcher.record`), each with
a kernel object of its own holding its arguments; a solve re-sets only what
changes (:meth:`Launch.set`) and enqueues the plan.  One-off launches share
one kernel object per name (:meth:`Launcher.launch`).  Every launch goes
through :meth:`Launcher.enqueue`, where an observer (a profiler) sees it.
"""
from __future__ import annotations

from dataclasses import dataclass

from .contract import SIGNATURES

try:
    import pyopencl as cl
except Exception:  # pragma: no cover - device.get_context reports it
    cl = None


@dataclass
class Launch:
    """One recorded launch: a kernel object with its arguments set.

    Attributes
    ----------
    name : str
        Kernel name (a key of :data:`~.contract.SIGNATURES`).
    kernel : pyopencl.Kernel
    grid, local : tuple
        Global and local work sizes.
    args : list
        The bound arguments, in the kernel's order.
    """

    name: str
    kernel: object
    grid: tuple
    local: tuple
    args: list

    def set(self, **values):
        """Re-bind some arguments by name."""
        signature = SIGNATURES[self.name]
        for name, value in values.items():
            i, bound = signature.bind_one(name, value)
            self.kernel.set_arg(i, bound)
            self.args[i] = bound


class Launcher:
    """Launches the kernels of one built program on one queue."""

    def __init__(self, queue, program):
        self.queue = queue
        self.program = program
        self._shared = {name: cl.Kernel(program, name) for name in SIGNATURES}
        self._recorded: dict = {}   # name -> kernel objects of the plans, reused
        self._in_use: dict = {}     # name -> how many of them the current plans use
        self.observer = None        # observer(name, args, event) after each launch

    def launch(self, name, grid, local, **args):
        """Bind ``args`` by name to the shared kernel object and enqueue it."""
        bound = SIGNATURES[name].bind(args)
        kernel = self._shared[name]
        kernel.set_args(*bound)
        self.enqueue(Launch(name, kernel, grid, local, bound))

    def record(self, name, grid, local, **args) -> Launch:
        """A launch with a kernel object of its own, its arguments set, for a plan."""
        objects = self._recorded.setdefault(name, [])
        used = self._in_use.get(name, 0)
        if used == len(objects):
            objects.append(cl.Kernel(self.program, name))
        self._in_use[name] = used + 1
        kernel = objects[used]
        bound = SIGNATURES[name].bind(args)
        kernel.set_args(*bound)
        return Launch(name, kernel, grid, local, bound)

    def forget_plans(self):
        """The recorded kernel objects are free for new plans."""
        self._in_use.clear()

    def enqueue(self, launch: Launch):
        event = cl.enqueue_nd_range_kernel(self.queue, launch.kernel, launch.grid, launch.local)
        if self.observer is not None:
            self.observer(launch.name, launch.args, event)
