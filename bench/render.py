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

import pyopencl as cl  # noqa: E402

from pvgcl.device import DeviceContext, get_context  # noqa: E402
from pvgcl.io.pvgfile import load as pvgcl_load  # noqa: E402
from pvgcl.rasterize import rasterize  # noqa: E402
from pvgcl.renderer import Renderer  # noqa: E402
from pvgcl.solver import MultigridSolver, build_system, scatter_solution  # noqa: E402
from pvgcl.solver.pool import default_pool  # noqa: E402
from pvgcl.solver.synthetic import add_random_region, synthetic_pvg  # noqa: E402

#: Size of the buffer copied to measure the device's bandwidth.
COPY_BYTES = 256 << 20
#: Minimum of every timed quantity, next to the median: the machine is
#: shared, and the minimum is the run least disturbed by other processes.
MINIMA = {}


def median_time(fn, repeats, key=None):
    times = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    if key:
        MINIMA[key] = min(times)
    return statistics.median(times), out


def copy_bandwidth(ctx, nbytes=COPY_BYTES):
    """Device buffer-to-buffer copy bandwidth in GB/s (bytes read + written)
    of an ``nbytes`` buffer."""
    nbytes = int(nbytes) // 4 * 4
    q = cl.CommandQueue(ctx.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
    a = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, nbytes)
    b = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, nbytes)
    cl.enqueue_fill_buffer(q, a, np.float32(1), 0, nbytes)
    cl.enqueue_fill_buffer(q, b, np.float32(0), 0, nbytes)
    q.finish()
    times = []
    for _ in range(5):
        ev = cl.enqueue_copy(q, b, a)
        ev.wait()
        times.append((ev.profile.end - ev.profile.start) * 1e-9)
    return 2 * nbytes / statistics.median(times) / 1e9


def profile_solve(ctx, mask, values, f, repeats, initial="coarse"):
    """Per-kernel device times of a cold solve and the modelled bytes moved.

    The per-iteration figures are meaningful for ``initial="pullpush"``, where
    every loop kernel belongs to the finest level's PCG (the nested cold start
    adds half-resolution PCG iterations to the loop kernels).  The loop
    kernels are those of the iteration plans; the traffic model is the
    kernels' declared reads and writes (:mod:`pvgcl.solver.contract`).
    """
    q = cl.CommandQueue(ctx.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
    pctx = DeviceContext(ctx.device, ctx.context, q)
    solver = MultigridSolver(pctx, mask.shape)
    solver.set_mask(mask, values)
    best = None
    for _ in range(repeats):
        with solver.trace() as trace:
            res = solver.solve(f, initial=initial)
        q.finish()
        per = trace.kernel_times()
        loop_names = {rec.name for rec in trace.records if rec.planned}
        loop = [rec for rec in trace.records if rec.name in loop_names]
        total = sum(per.values())
        if best is None or total < best["kernel_total_s"]:
            best = {"kernel_total_s": total, "per_kernel_s": per,
                    "iterations": res.iterations, "vcycles": res.vcycles,
                    "loop_time_s": sum(rec.seconds for rec in loop),
                    "loop_bytes": sum(rec.bytes_moved for rec in loop)}
    # The loop kernels run once per V-cycle (the last V-cycle only confirms
    # convergence, the CG kernels after it return at once: count V-cycles).
    best["bytes_per_iteration"] = best["loop_bytes"] / max(best["vcycles"], 1)
    best["time_per_iteration_s"] = best["loop_time_s"] / max(best["vcycles"], 1)
    return best


def peers(A, b, mask, values, free_index, repeats, which):
    import scipy.sparse.linalg as spla
    out = {}
    Acsc = A.tocsc()
    direct = None
    if "spsolve" in which:
        t, x = median_time(lambda: spla.spsolve(Acsc, b), repeats)
        direct = x
        out["spsolve"] = {"time_s": t}
    if "splu" in which or direct is None:
        def lu_solve():
            t0 = time.perf_counter()
            lu = spla.splu(Acsc, permc_spec="MMD_AT_PLUS_A")
            t1 = time.perf_counter()
            return lu.solve(b), t1 - t0
        t, (x, t_factor) = median_time(lu_solve, repeats)
        direct = x if direct is None else direct
        out["splu"] = {"time_s": t, "factor_s": t_factor}
    u_direct = scatter_solution(mask, values, free_index, direct)
    if "pyamg" in which:
        import pyamg

        def amg():
            t0 = time.perf_counter()
            ml = pyamg.smoothed_aggregation_solver(A)
            t1 = time.perf_counter()
            xs = np.stack([ml.solve(b[:, c], tol=1e-6, accel="cg") for c in range(3)], 1)
            return xs, t1 - t0
        t, (x, t_setup) = median_time(amg, repeats)
        u = scatter_solution(mask, values, free_index, x)
        out["pyamg"] = {"time_s": t, "setup_s": t_setup,
                        "max_err": float(np.abs(u - u_direct).max())}
    return out, u_direct


def bench_pvg(pvg, label, args, ctx):
    """All measurements on one PVG (a synthetic system or a ``--pvg`` file)."""
    MINIMA.clear()
    rng = np.random.default_rng(args.seed)
    system = rasterize(pvg)
    mask, values, f = system.mask, system.values, system.laplacian
    row = {"label": label, "shape": list(mask.shape), "dirichlet_ratio": float(mask.mean()),
           "regions": len(pvg.regions), "curves": len(pvg.curves), "fields": sorted(pvg.fields)}

    # warm-up: builds the OpenCL program once
    Renderer(pvg, device=ctx).render()

    def cold():
        r = Renderer(pvg, device=ctx)
        img = r.render()
        r.close()
        return img, r.last_stats

    def first():
        default_pool.clear()
        return cold()
    row["first_render_s"] = median_time(first, args.repeats, "first_render")[0]
    t_cold, (img, st) = median_time(cold, args.repeats, "cold_render")
    row["cold_render_s"] = t_cold
    row["cold_iterations"] = st["iterations"]
    row["cold_coarse_iterations"] = st["coarse_iterations"]
    row["cold_phases_s"] = st["times"]

    solver = MultigridSolver(ctx, mask.shape)
    solver.set_mask(mask, values)
    t_solve, res = median_time(lambda: solver.solve(f), args.repeats, "cold_solve")
    row["cold_solve_s"] = t_solve
    row["solve_iterations"] = res.iterations

    # warm re-render after adding one region (middle edit)
    r = Renderer(pvg, device=ctx)
    r.render()
    warm_t, warm_it = [], []
    for _ in range(args.repeats):
        region = add_random_region(pvg, rng)
        t = time.perf_counter()
        r.render()
        warm_t.append(time.perf_counter() - t)
        warm_it.append(r.last_stats["iterations"])
        pvg.remove_region(region)
        r.render()
    row["warm_region_s"] = statistics.median(warm_t)
    MINIMA["warm_region"] = min(warm_t)
    row["warm_region_iterations"] = statistics.median(warm_it)
    # warm re-render after changing one curve's colours (base edit)
    curve = pvg.curves[0]
    left0 = curve.left.copy()
    col_t, col_it = [], []
    for i in range(args.repeats):
        curve.set_colors(left=np.clip(left0 * (0.9 if i % 2 == 0 else 1.0) + 0.02, 0, 1))
        t = time.perf_counter()
        r.render()
        col_t.append(time.perf_counter() - t)
        col_it.append(r.last_stats["iterations"])
    curve.set_colors(left=left0)
    row["warm_colour_s"] = statistics.median(col_t)
    MINIMA["warm_colour"] = min(col_t)
    row["warm_colour_iterations"] = statistics.median(col_it)
    # warm re-render after a light edit: one region's P × 1.5 (and back)
    if pvg.regions:
        light_t, light_it = [], []
        for i in range(args.repeats):
            region = pvg.regions[i % len(pvg.regions)]
            region.scale_laplacian(1.5)
            t = time.perf_counter()
            r.render()
            light_t.append(time.perf_counter() - t)
            light_it.append(r.last_stats["iterations"])
            region.scale_laplacian(1 / 1.5)
            r.render()
        row["warm_light_s"] = statistics.median(light_t)
        MINIMA["warm_light"] = min(light_t)
        row["warm_light_iterations"] = statistics.median(light_it)

    row["footprint_bytes"] = solver.device_bytes()
    row["profile"] = profile_solve(ctx, mask, values, f, args.repeats)
    row["profile_pullpush"] = profile_solve(ctx, mask, values, f, args.repeats, "pullpush")

    if args.peers:
        A, b, free_index = build_system(mask, values, f)
        peer, u_direct = peers(A, b, mask, values, free_index, args.peer_repeats, args.peers)
        row["peers"] = peer
        row["max_err_render"] = float(np.abs(img - np.clip(u_direct, 0, 1)).max())
        row["max_err_solve"] = float(np.abs(res.u - u_direct).max())
    row["minima_s"] = dict(MINIMA)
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
    ctx = get_context(args.device)
    load0 = os.getloadavg()
    print(f"device: {ctx.name}; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    bw = copy_bandwidth(ctx)
    print(f"device copy bandwidth ({COPY_BYTES >> 20} MB buffer copy): {bw:.1f} GB/s")
    rows = []
    cases = [(f"synthetic {n}²", lambda n=n: synthetic_pvg(n, n, seed=args.seed, n_regions=8))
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
    main()
