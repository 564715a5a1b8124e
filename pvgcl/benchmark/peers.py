"""Other implementations timed in the same run: the solver's and FLIP's peers.

scipy's ``spsolve`` / ``splu`` are always there (scipy is a dependency);
pyamg and NVIDIA's flip-evaluator are optional (the ``[test]`` extra): when
one is absent, :func:`available` says why and the benchmark notes it.
"""
from __future__ import annotations

import importlib.util
import time

import numpy as np

from .measure import timed

#: Optional peers: importable module → what it is a peer of.
OPTIONAL = {"pyamg": "solver", "flip_evaluator": "FLIP"}
#: pyamg's stop tolerance (relative residual) and Krylov acceleration.
PYAMG_TOL, PYAMG_ACCEL = 1e-6, "cg"


def available(module: str) -> bool:
    """Whether an optional peer can be imported."""
    return importlib.util.find_spec(module) is not None


def absent_peers() -> dict:
    """``{module: note}`` for each optional peer that is not installed."""
    return {name: f"not installed (pip install {name.replace('_', '-')}); no {what} ratio"
            for name, what in OPTIONAL.items() if not available(name)}


def sparse_peers(mask, values, f, repeats: int, which=("spsolve", "splu", "pyamg")):
    """Time CPU sparse solvers on the exact system of the renderer.

    The system is :func:`pvgcl.solver.build_system`'s, so every solver
    solves the identical problem.

    Parameters
    ----------
    mask : (H, W) bool
    values, f : (H, W, 3) float32
    repeats : int
    which : iterable of str
        Among ``"spsolve"``, ``"splu"`` (factor + 3 solves) and ``"pyamg"``
        (smoothed aggregation, tol :data:`PYAMG_TOL`, CG, one solve per
        channel); pyamg is skipped when not installed.

    Returns
    -------
    peers : dict
        ``{name: {"time_s", "min_s", …}}`` (splu: ``factor_s``; pyamg:
        ``setup_s`` and ``max_err`` against the direct solve).
    u_direct : (H, W, 3) float64 ndarray
        The direct solution (spsolve's or splu's).
    """
    import scipy.sparse.linalg as spla
    from ..solver import build_system, scatter_solution
    A, b, free_index = build_system(mask, values, f)
    Acsc = A.tocsc()
    out, direct = {}, None
    if "spsolve" in which:
        t = timed(lambda: spla.spsolve(Acsc, b), repeats)
        direct = t.result
        out["spsolve"] = {"time_s": t.median, "min_s": t.minimum}
    if "splu" in which or direct is None:
        def lu_solve():
            start = time.perf_counter()
            lu = spla.splu(Acsc, permc_spec="MMD_AT_PLUS_A")
            factor = time.perf_counter() - start
            return lu.solve(b), factor
        t = timed(lu_solve, repeats)
        direct = t.result[0] if direct is None else direct
        if "splu" in which:
            out["splu"] = {"time_s": t.median, "min_s": t.minimum, "factor_s": t.result[1]}
    u_direct = scatter_solution(mask, values, free_index, direct)
    if "pyamg" in which and available("pyamg"):
        import pyamg

        def amg():
            start = time.perf_counter()
            ml = pyamg.smoothed_aggregation_solver(A)
            setup = time.perf_counter() - start
            xs = np.stack([ml.solve(b[:, c], tol=PYAMG_TOL, accel=PYAMG_ACCEL) for c in range(3)], 1)
            return xs, setup
        t = timed(amg, repeats)
        u = scatter_solution(mask, values, free_index, t.result[0])
        out["pyamg"] = {"time_s": t.median, "min_s": t.minimum, "setup_s": t.result[1],
                        "max_err": float(np.abs(u - u_direct).max())}
    return out, u_direct


def flip_evaluator_map(reference, test, ppd):
    """NVIDIA flip-evaluator's FLIP map and its reported mean (LDR, sRGB inputs).

    Parameters
    ----------
    reference, test : (H, W, 3) float in [0, 1]
    ppd : float

    Returns
    -------
    (H, W) float32 ndarray, float
    """
    import flip_evaluator
    # it reads non-contiguous or non-float32 arrays as garbage
    reference = np.ascontiguousarray(reference, dtype=np.float32)
    test = np.ascontiguousarray(test, dtype=np.float32)
    emap, mean, _ = flip_evaluator.evaluate(reference, test, "LDR", inputsRGB=True,
                                            applyMagma=False, computeMeanError=True,
                                            parameters={"ppd": float(ppd)})
    return emap[..., 0], float(mean)
