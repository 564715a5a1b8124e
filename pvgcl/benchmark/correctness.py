"""Correctness gate: a device is timed only after its results are checked.

- Render: a 256² synthetic PVG (two-sided curves, overlapping regions, a
  residual field) rendered on the device against the exact sparse solve of
  the same system (:func:`pvgcl.solver.reference_solve`, SuperLU), clamped
  like the render: max error ≤ :data:`RENDER_TOL`.
- FLIP: the device's map of :func:`~pvgcl.benchmark.data.flip_pair`
  against NVIDIA's flip-evaluator when installed (the tolerances of
  ``tests/test_metrics_flip.py``), else against flip-evaluator's known
  answer for that pair (:data:`FLIP_KNOWN_ANSWER`, which a test keeps equal
  to flip-evaluator's result).

Any exception on the device (a kernel that fails to build or launch) fails
the check with its message.
"""
from __future__ import annotations

import numpy as np

from .data import flip_pair
from .peers import available, flip_evaluator_map

#: Side of the checked render and FLIP pair (pixels).
GATE_SIZE = 256
#: Seed of the checked render's PVG, and its regions.
GATE_SEED, GATE_REGIONS = 5, 4
#: Render: max |device − exact| (colour units): half an 8-bit step.
RENDER_TOL = 0.5 / 255
#: FLIP against flip-evaluator's map: 99.9th percentile and max of |Δ| per
#: pixel, |Δ| of the mean (as tests/test_metrics_flip.py).
FLIP_TOL_P999, FLIP_TOL_MAX, FLIP_TOL_MEAN = 1e-5, 2e-4, 1e-5
#: flip-evaluator 1.6 on ``flip_pair(256)`` at the default 67.02 ppd: the
#: exact mean of its map and the map's 50th, 90th, 99th percentiles; the
#: device must match each within FLIP_TOL_KNOWN.
FLIP_KNOWN_ANSWER = {"mean": 0.17470700, "p50": 0.15777621, "p90": 0.23695645, "p99": 0.70254177}
FLIP_TOL_KNOWN = 2e-5


def device_render(pvg, ctx):
    """Render ``pvg`` on ``ctx`` with a fresh :class:`~pvgcl.renderer.Renderer`."""
    from ..renderer import render
    return render(pvg, device=ctx)


def device_flip(reference, test, ctx):
    """The device's FLIP map and mean (default ppd)."""
    from ..metrics import FlipScorer
    return FlipScorer(reference.shape, device=ctx).score(reference, test)


def check_render(ctx, render_fn=device_render) -> dict:
    """Render check of one device.

    Parameters
    ----------
    ctx : DeviceContext
    render_fn : callable
        ``render_fn(pvg, ctx) -> (H, W, 3) image``; the tests inject a
        faulty one to see the gate fail.

    Returns
    -------
    dict
        ``passed``, ``max_err`` (colour units, or None), ``tol``, ``error``
        (None or the reason).
    """
    from ..rasterize import rasterize
    from ..solver import reference_solve
    from ..solver.synthetic import synthetic_pvg
    out = {"passed": False, "max_err": None, "tol": RENDER_TOL, "error": None}
    pvg = synthetic_pvg(GATE_SIZE, GATE_SIZE, seed=GATE_SEED, n_regions=GATE_REGIONS)
    system = rasterize(pvg)
    exact = np.clip(reference_solve(system.mask, system.values, system.laplacian), 0, 1)
    try:
        image = np.asarray(render_fn(pvg, ctx), dtype=np.float64)
    except Exception as exc:  # a device that cannot render fails the check, with why
        out["error"] = f"render failed: {one_line(exc)}"
        return out
    if image.shape != exact.shape or not np.all(np.isfinite(image)):
        out["error"] = (f"render returned {image.shape} with non-finite values" if image.shape
                        == exact.shape else f"render returned shape {image.shape}, not {exact.shape}")
        return out
    out["max_err"] = float(np.abs(image - exact).max())
    out["passed"] = out["max_err"] <= RENDER_TOL
    if not out["passed"]:
        out["error"] = (f"render differs from the exact solve by {out['max_err'] * 255:.3f}/255 "
                        f"(tolerance {RENDER_TOL * 255:.1f}/255)")
    return out


def check_flip(ctx, flip_fn=device_flip) -> dict:
    """FLIP check of one device.

    Parameters
    ----------
    ctx : DeviceContext
    flip_fn : callable
        ``flip_fn(reference, test, ctx) -> (map, mean)``.

    Returns
    -------
    dict
        ``passed``, ``oracle`` (``"flip-evaluator"`` or ``"known answer"``),
        ``max_err`` (largest deviation found), ``error``.
    """
    reference, test = flip_pair(GATE_SIZE)
    oracle = "flip-evaluator" if available("flip_evaluator") else "known answer"
    out = {"passed": False, "oracle": oracle, "max_err": None, "error": None}
    try:
        emap, mean = flip_fn(reference, test, ctx)
        emap = np.asarray(emap, dtype=np.float64)
    except Exception as exc:  # as for the render
        out["error"] = f"FLIP failed: {one_line(exc)}"
        return out
    if emap.shape != reference.shape[:2] or not np.all(np.isfinite(emap)):
        out["error"] = f"FLIP returned a map of shape {emap.shape} or with non-finite values"
        return out
    if oracle == "flip-evaluator":
        from ..metrics import DEFAULT_PPD
        theirs, _ = flip_evaluator_map(reference, test, DEFAULT_PPD)
        diff = np.abs(emap - theirs)
        checks = {"p99.9 |Δ|": (float(np.percentile(diff, 99.9)), FLIP_TOL_P999),
                  "max |Δ|": (float(diff.max()), FLIP_TOL_MAX),
                  "|Δ mean|": (abs(float(mean) - float(theirs.mean(dtype=np.float64))), FLIP_TOL_MEAN)}
    else:
        ours = {"mean": float(mean), "p50": float(np.percentile(emap, 50)),
                "p90": float(np.percentile(emap, 90)), "p99": float(np.percentile(emap, 99))}
        checks = {f"|Δ {k}|": (abs(ours[k] - v), FLIP_TOL_KNOWN) for k, v in FLIP_KNOWN_ANSWER.items()}
    out["max_err"] = max(value for value, _ in checks.values())
    failed = [f"{k} {value:.2e} > {tol:.0e}" for k, (value, tol) in checks.items() if value > tol]
    out["passed"] = not failed
    if failed:
        out["error"] = f"FLIP differs from the {oracle}: " + ", ".join(failed)
    return out


def check_device(ctx, render_fn=device_render, flip_fn=device_flip) -> dict:
    """Both checks; ``passed`` only if both pass, ``error`` the first reason."""
    render = check_render(ctx, render_fn)
    flip = check_flip(ctx, flip_fn)
    errors = [c["error"] for c in (render, flip) if c["error"]]
    return {"passed": render["passed"] and flip["passed"], "render": render, "flip": flip,
            "error": errors[0] if errors else None}


def one_line(exc) -> str:
    """An exception as one line: its type and the first line of its message."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")
