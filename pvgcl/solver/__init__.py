"""Solvers of the PVG rendering problem.

- :class:`MultigridSolver` / :func:`solve`: matrix-free masked geometric
  multigrid as a preconditioner for conjugate gradient, on any OpenCL device
  (``kernels/multigrid.cl``); three channels at once, convergence tested on
  the device.
- :func:`reference_solve`: the exact CPU solve (SuperLU) of the same system,
  assembled once by :func:`build_system` (also used by the benchmark's peers).
- :func:`pin_islands`: the documented rule for a mask without Dirichlet pixels.
"""
from .reference import build_system, reference_solve, pin_islands, scatter_solution
from .multigrid import MultigridSolver, SolveResult, solve, DEFAULT_TOL, DEFAULT_MAX_ITER

__all__ = ["MultigridSolver", "SolveResult", "solve", "build_system", "reference_solve",
           "pin_islands", "scatter_solution", "DEFAULT_TOL", "DEFAULT_MAX_ITER"]
