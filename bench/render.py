"""Benchmark of the PVG renderer against CPU sparse peers on the same system.

Usage::

    python bench/render.py                      # 512² and 1024², all peers
    python bench/render.py --sizes 1024 --repeats 7 --peer-repeats 3
    python bench/render.py --no-peers --json out.json
    python bench/render.py --pvg portrait.pvg --peers pyamg   # a real PVG instead

For each size a :class:`~pvgcl.model.HierarchicalPVG` is generated with
random two-sided curves (~3 % of the pixels on the mask), overlapping
highlight/shadow regions and a smooth residual field
(:func:`pvgcl.solver.synthetic.synthetic_pvg`).  Measured, as medians of
``--repeats`` runs:

- pvgcl cold render (fresh :class:`~pvgcl.renderer.Renderer`, no previous
  solution: rasterize, upload, nested-iteration multigrid-PCG, download; its
  solver's device buffers come from the solver pool, as when rendering PVG
  after PVG), the first render (empty pool: buffers allocated too) and the
  solver alone;
- warm re-render after adding one region (middle edit: f re-upload),
  after changing one curve's colours (base edit: values re-upload) and
  after a light edit (one region's P × 1.5);
- on the identical system from :func:`pvgcl.solver.build_system`: scipy
  ``spsolve``, ``splu`` (factor + 3 solves) and pyamg smoothed aggregation
  (tol 1e-6, ``accel='cg'``, one solve per channel);
- max error of each against the direct solve; PCG iterations;
- per-kernel device times (profiling queue), the modelled bytes a PCG
  iteration moves (V-cycle + CG vector updates, from the buffers each
  kernel reads and writes) and the device's copy bandwidth (256 MB buffer
  copy), i.e. how close an iteration is to the bandwidth bound.

Other engineers share the machine: the load average is printed before and
after; compare medians, not single runs.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pvgcl.benchmark.data import bench_pvg as synthetic_bench_pvg  # noqa: E402
from pvgcl.benchmark.measure import (COPY_BYTES, copy_bandwidth, profile_solve,  # noqa: E402
                                     render_timings, solver_footprint, timed)
from pvgcl.benchmark.peers import sparse_peers  # noqa: E402
from pvgcl.device import get_context  # noqa: E402
from pvgcl.errors import DeviceError  # noqa: E402
from pvgcl.io.pvgfile import load as pvgcl_load  # noqa: E402
from pvgcl.rasterize import rasterize  # noqa: E402
from pvgcl.solver import MultigridSolver  # noqa: E402


def edit_times(renderer, edit, undo, repeats):
    """Median time and iterations of re-renders after ``edit(i)`` (``undo(i)`` after each)."""
    times, iterations = [], []
    for i in range(repeats):
        edit(i)
        t = time.perf_counter()
        renderer.render()
        times.append(time.perf_counter() - t)
        iterations.append(renderer.last_stats["iterations"])
        if undo is not None:
            undo(i)
            renderer.render()
    return statistics.median(times), min(times), statistics.median(iterations)


def bench_pvg(pvg, label, args, ctx):
    """All measurements on one PVG (a synthetic system or a ``--pvg`` file)."""
    rng = np.random.default_rng(args.seed)
    system = rasterize(pvg)
    mask, values, f = system.mask, system.values, system.laplacian
    row = {"label": label, "shape": list(mask.shape), "dirichlet_ratio": float(mask.mean()),
           "regions": len(pvg.regions), "curves": len(pvg.curves), "fields": sorted(pvg.fields)}
    minima = {}

    # first (empty pool), cold (pooled solver) and warm after adding a region:
    # the same measurements as `pvgcl bench`
    t = render_timings(pvg, ctx, args.repeats, rng)
    img = t["cold"].result[0]
    st = t["cold_stats"]
    for key in ("first", "cold", "warm_region"):
        name = f"{key}_render" if key != "warm_region" else key
        row[f"{name}_s"] = t[key].median
        minima[name] = t[key].minimum
    row["cold_iterations"] = st["iterations"]
    row["cold_coarse_iterations"] = st["coarse_iterations"]
    row["cold_phases_s"] = st["times"]
    row["warm_region_iterations"] = t["warm_region_iterations"]
    r = t["renderer"]

    solver = MultigridSolver(ctx, mask.shape)
    solver.set_mask(mask, values)
    solve = timed(lambda: solver.solve(f), args.repeats)
    res = solve.result
    row["cold_solve_s"], minima["cold_solve"] = solve.median, solve.minimum
    row["solve_iterations"] = res.iterations

    # warm re-render after changing one curve's colours (base edit)
    curve = pvg.curves[0]
    left0 = curve.left.copy()
    row["warm_colour_s"], minima["warm_colour"], row["warm_colour_iterations"] = edit_times(
        r, lambda i: curve.set_colors(left=np.clip(left0 * (0.9 if i % 2 == 0 else 1.0) + 0.02, 0, 1)),
        None, args.repeats)
    curve.set_colors(left=left0)
    # warm re-render after a light edit: one region's P × 1.5 (and back)
    if pvg.regions:
        regions = pvg.regions
        row["warm_light_s"], minima["warm_light"], row["warm_light_iterations"] = edit_times(
            r, lambda i: regions[i % len(regions)].scale_laplacian(1.5),
            lambda i: regions[i % len(regions)].scale_laplacian(1 / 1.5), args.repeats)
    r.close()

    row["footprint_bytes"] = solver_footprint(solver)
    row["profile"] = profile_solve(ctx, mask, values, f, args.repeats)
    row["profile_pullpush"] = profile_solve(ctx, mask, values, f, args.repeats, "pullpush")

    if args.peers:
        peer, u_direct = sparse_peers(mask, values, f, args.peer_repeats, args.peers)
        row["peers"] = peer
        row["max_err_render"] = float(np.abs(img - np.clip(u_direct, 0, 1)).max())
        row["max_err_solve"] = float(np.abs(res.u - u_direct).max())
    row["minima_s"] = minima
    return row


def report(row, bw):
    h, w = row["shape"]
    print(f"\n== {row['label']}: {h}×{w}×3, {row['dirichlet_ratio'] * 100:.1f}% Dirichlet, "
          f"{row['curves']} curves, {row['regions']} regions, fields {row['fields']} ==")
    mins = row["minima_s"]
    print("(times are medians; minima: "
          + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in mins.items()) + " ms)")
    print(f"pvgcl cold render      {row['cold_render_s'] * 1e3:8.1f} ms  "
          f"({row['cold_iterations']} PCG iterations + {row['cold_coarse_iterations']} at half "
          f"resolution; phases "
          + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in row["cold_phases_s"].items()) + " ms)")
    print(f"pvgcl first render     {row['first_render_s'] * 1e3:8.1f} ms  "
          f"(as cold, plus allocating the solver's device buffers: an empty solver pool)")
    print(f"pvgcl cold solve only  {row['cold_solve_s'] * 1e3:8.1f} ms  "
          f"({row['solve_iterations']} iterations, upload f + solve + download)")
    print(f"warm, region added     {row['warm_region_s'] * 1e3:8.1f} ms  "
          f"({row['warm_region_iterations']:.0f} iterations; "
          f"{row['warm_region_s'] / row['cold_render_s']:.2f}× cold)")
    print(f"warm, colours changed  {row['warm_colour_s'] * 1e3:8.1f} ms  "
          f"({row['warm_colour_iterations']:.0f} iterations)")
    if "warm_light_s" in row:
        print(f"warm, a region's P×1.5 {row['warm_light_s'] * 1e3:8.1f} ms  "
              f"({row['warm_light_iterations']:.0f} iterations; "
              f"{row['warm_light_s'] / row['cold_render_s']:.2f}× cold)")
    if "peers" in row:
        print(f"max error vs direct    render (clamped) {row['max_err_render'] * 255:.3f}/255, "
              f"solver {row['max_err_solve'] * 255:.3f}/255")
        for name, p in row["peers"].items():
            extra = ", ".join(f"{k} {v * 1e3:.0f} ms" if k.endswith("_s") else
                              f"{k} {v * 255:.4f}/255" for k, v in p.items() if k != "time_s")
            print(f"{name:22s} {p['time_s'] * 1e3:8.1f} ms  "
                  f"({p['time_s'] / row['cold_render_s']:.1f}× pvgcl cold render; {extra})")
    prof = row["profile"]
    per = sorted(prof["per_kernel_s"].items(), key=lambda kv: -kv[1])
    print(f"device kernels of a cold solve (best of runs) {prof['kernel_total_s'] * 1e3:.1f} ms: "
          + ", ".join(f"{k[3:]} {v * 1e3:.1f}" for k, v in per[:8]) + " ms")
    pp = row["profile_pullpush"]
    bpi = pp["bytes_per_iteration"]
    tpi = pp["time_per_iteration_s"]
    bound = bpi / (bw * 1e9)
    print(f"per PCG iteration (finest level, V-cycle + CG updates): {bpi / 1e6:.0f} MB modelled "
          f"traffic in {tpi * 1e3:.1f} ms of kernels = {bpi / tpi / 1e9:.1f} GB/s; copy bandwidth "
          f"{bw:.1f} GB/s → streaming bound {bound * 1e3:.1f} ms; {tpi / bound:.2f}× the bound "
          f"(below 1: kernels re-read what the previous one left in the last-level cache; "
          f"device buffers {row['footprint_bytes'] / 1e6:.0f} MB)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--pvg", nargs="*", default=[],
                    help=".pvg files to measure instead of the synthetic systems (e.g. from "
                         "pvgcl vectorize)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--peer-repeats", type=int, default=3)
    ap.add_argument("--peers", nargs="*", default=["spsolve", "splu", "pyamg"])
    ap.add_argument("--no-peers", dest="peers", action="store_const", const=[])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    try:
        ctx = get_context(args.device)
    except DeviceError as exc:
        print(f"bench/render.py: error: {exc}", file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    print(f"device: {ctx.name}; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    bw = copy_bandwidth(ctx)
    print(f"device copy bandwidth ({COPY_BYTES >> 20} MB buffer copy): {bw:.1f} GB/s")
    rows = []
    cases = [(f"synthetic {n}²", lambda n=n: synthetic_bench_pvg(n, seed=args.seed))
             for n in (args.sizes if not args.pvg else [])]
    cases += [(Path(p).name, lambda p=p: pvgcl_load(p)) for p in args.pvg]
    for label, make in cases:
        row = bench_pvg(make(), label, args, ctx)
        report(row, bw)
        rows.append(row)
    load1 = os.getloadavg()
    print(f"\nload average at the end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"device": ctx.name, "copy_bandwidth_GBps": bw,
                                               "load": [load0, load1], "rows": rows}, indent=1))


if __name__ == "__main__":
    sys.exit(main())
