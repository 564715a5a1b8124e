"""Measuring primitives shared by ``pvgcl bench`` and the ``bench/*.py`` scripts.

Wall times are medians of repeated runs (with the minimum: on a shared
machine it is the run least disturbed by other processes); device times
come from a profiling queue.  The solver's memory traffic is modelled from
the buffers each kernel launch receives (:func:`launch_bytes`).
"""
from __future__ import annotations

import collections
import re
import statistics
import time
from dataclasses import dataclass

import numpy as np

from ..pocl_target import retargeted_cpu

#: Size of the buffer copied to measure a device's bandwidth (bytes), at
#: most this fraction of its global memory.
COPY_BYTES = 256 << 20
COPY_MEMORY_FRACTION = 1 / 8
#: Copies timed for the bandwidth (the median is reported).
COPY_REPEATS = 5
#: The solver's kernels that run once per V-cycle of a PCG iteration: the
#: traffic of one iteration is theirs (the set-up, first-guess and
#: download kernels run once per solve).
LOOP_KERNELS = frozenset((
    "mg_residual", "mg_restrict", "mg_smooth_pre", "mg_prolong_red", "mg_sweep",
    "mg_sweep_dot", "mg_cg_direction", "mg_cg_update", "mg_cg_beta", "mg_cg_alpha",
    "mg_reduce_partials", "mg_tail"))
#: Arguments (by name, as in ``kernels/multigrid.cl``) that a kernel reads
#: and writes in place: they move twice.  Every other buffer argument moves
#: once (read, or written); a buffer passed twice counts once, so the small
#: levels' ``mg_tail`` (passing over each level several times) is a lower
#: bound.
IN_PLACE = {"mg_cg_direction": frozenset({"x"})}


@dataclass
class Timing:
    """Median and minimum wall time of repeated runs (seconds), and the last result."""

    median: float
    minimum: float
    result: object = None


def timed(fn, repeats: int) -> Timing:
    """Run ``fn()`` ``repeats`` times; median and minimum wall time."""
    times = []
    out = None
    for _ in range(max(int(repeats), 1)):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return Timing(statistics.median(times), min(times), out)


def copy_bandwidth(ctx, nbytes: int = COPY_BYTES) -> float:
    """Device buffer-to-buffer copy bandwidth in GB/s (bytes read + written).

    Parameters
    ----------
    ctx : pvgcl.device.DeviceContext
    nbytes : int
        Buffer size, lowered to :data:`COPY_MEMORY_FRACTION` of the device's
        global memory.

    Returns
    -------
    float
        Median of :data:`COPY_REPEATS` profiled copies, 10⁹ bytes per second.
    """
    import pyopencl as cl
    nbytes = int(min(nbytes, ctx.device.global_mem_size * COPY_MEMORY_FRACTION)) // 4 * 4
    queue = cl.CommandQueue(ctx.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
    a = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, nbytes)
    b = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, nbytes)
    cl.enqueue_fill_buffer(queue, a, np.float32(1), 0, nbytes)
    cl.enqueue_fill_buffer(queue, b, np.float32(0), 0, nbytes)
    queue.finish()
    times = []
    for _ in range(COPY_REPEATS):
        event = cl.enqueue_copy(queue, b, a)
        event.wait()
        times.append((event.profile.end - event.profile.start) * 1e-9)
    a.release()
    b.release()
    return 2 * nbytes / statistics.median(times) / 1e9


def device_info(ctx) -> dict:
    """What identifies a device: names, vendor, driver and OpenCL versions, sizes."""
    import pyopencl as cl
    dev = ctx.device
    return {
        "name": dev.name.strip(), "vendor": dev.vendor.strip(),
        "driver": dev.driver_version.strip(), "opencl_version": dev.version.strip(),
        "type": cl.device_type.to_string(dev.type).replace("ALL | ", ""),
        "platform": dev.platform.name.strip(), "platform_version": dev.platform.version.strip(),
        "compute_units": int(dev.max_compute_units), "global_memory_bytes": int(dev.global_mem_size),
        "max_work_group_size": int(dev.max_work_group_size),
        "gpu_code_paths": bool(ctx.gpu_code_paths), "work_group_limit": int(ctx.max_work_group_size),
        "compiler_cpu": retargeted_cpu(dev),
    }


_SIGNATURE = re.compile(r"__kernel\s+(?:__attribute__\s*\(\(.*?\)\)\s*)?void\s+(\w+)\s*\(([^)]*)\)",
                        re.S)


def kernel_argument_names(program: str = "multigrid") -> dict:
    """``{kernel: [argument names in order]}`` read from ``kernels/<program>.cl``."""
    from ..device import kernel_source
    names = {}
    for kernel, params in _SIGNATURE.findall(kernel_source(program)):
        names[kernel] = [re.findall(r"\w+", p)[-1] for p in params.split(",") if p.strip()]
    return names


def launch_bytes(kernel: str, args, names: dict) -> int:
    """Modelled bytes a launch moves: each distinct buffer argument once, the
    :data:`IN_PLACE` ones twice.  ``names`` is :func:`kernel_argument_names`."""
    import pyopencl as cl
    in_place = IN_PLACE.get(kernel, frozenset())
    arg_names = names.get(kernel, ())
    seen, total = set(), 0
    for i, arg in enumerate(args):
        if isinstance(arg, cl.Buffer) and arg.int_ptr not in seen:
            seen.add(arg.int_ptr)
            name = arg_names[i] if i < len(arg_names) else None
            total += arg.size * (2 if name in in_place else 1)
    return total


def profile_solve(ctx, mask, values, f, repeats: int, initial: str = "coarse") -> dict:
    """Per-kernel device times of a cold solve and the modelled traffic.

    A solver on a profiling queue of ``ctx``'s device solves the system
    ``repeats`` times; the run with the least kernel time is kept.

    Parameters
    ----------
    ctx : DeviceContext
    mask : (H, W) bool
    values, f : (H, W, 3) float32
    repeats : int
    initial : str
        The solver's first guess (see :meth:`MultigridSolver.solve`).  The
        per-iteration figures are those of the finest level's PCG for
        ``"pullpush"`` (the nested cold start adds half-resolution
        iterations to the loop kernels).

    Returns
    -------
    dict
        ``kernel_total_s``, ``per_kernel_s`` ({kernel: seconds}),
        ``iterations``, ``vcycles``, ``loop_time_s``, ``loop_bytes``,
        ``bytes_per_iteration`` and ``time_per_iteration_s`` (per V-cycle).
    """
    import pyopencl as cl
    from ..device import DeviceContext
    from ..solver import MultigridSolver
    queue = cl.CommandQueue(ctx.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
    solver = MultigridSolver(DeviceContext(ctx.device, ctx.context, queue), mask.shape)
    solver.set_mask(mask, values)
    names = kernel_argument_names()
    log = []
    solver.observe_launches(lambda name, args, event: log.append((name, list(args), event)))
    best = None
    for _ in range(max(int(repeats), 1)):
        log.clear()
        res = solver.solve(f, initial=initial)
        queue.finish()
        per = collections.defaultdict(float)
        loop_time = loop_bytes = 0.0
        for name, args, event in log:
            dt = (event.profile.end - event.profile.start) * 1e-9
            per[name] += dt
            if name in LOOP_KERNELS:
                loop_time += dt
                loop_bytes += launch_bytes(name, args, names)
        total = sum(per.values())
        if best is None or total < best["kernel_total_s"]:
            best = {"kernel_total_s": total, "per_kernel_s": dict(per),
                    "iterations": res.iterations, "vcycles": res.vcycles,
                    "loop_time_s": loop_time, "loop_bytes": loop_bytes}
    solver.observe_launches(None)
    # The loop kernels run once per V-cycle (the last V-cycle only confirms
    # convergence; the CG kernels after it return at once): count V-cycles.
    best["bytes_per_iteration"] = best["loop_bytes"] / max(best["vcycles"], 1)
    best["time_per_iteration_s"] = best["loop_time_s"] / max(best["vcycles"], 1)
    return best


def solver_footprint(solver) -> int:
    """Bytes of a solver's device arrays (each counted once)."""
    return solver.device_bytes()


def render_timings(pvg, ctx, repeats: int, rng) -> dict:
    """Wall times of rendering ``pvg`` on ``ctx``, as a user meets them.

    - ``first``: a new :class:`~pvgcl.renderer.Renderer` with an empty
      solver pool (device buffers allocated too);
    - ``cold``: a new renderer whose solver comes from the pool (as when
      rendering PVG after PVG), no previous solution;
    - ``warm_region``: re-render after adding one random region
      (:func:`pvgcl.solver.synthetic.add_random_region`), removed again
      after each run (after one untimed edit that builds the window solver).

    Returns
    -------
    dict
        ``{"first": Timing, "cold": Timing, "warm_region": Timing}``, the
        cold render's ``last_stats`` as ``"cold_stats"``, the warm ones'
        median iterations as ``"warm_region_iterations"`` and the warm
        renderer (open: the caller measures further edits and closes it) as
        ``"renderer"``.
    """
    from ..renderer import Renderer
    from ..solver.pool import default_pool
    from ..solver.synthetic import add_random_region

    Renderer(pvg, device=ctx).render()          # builds the programs once

    def cold():
        renderer = Renderer(pvg, device=ctx)
        image = renderer.render()
        renderer.close()
        return image, renderer.last_stats

    def first():
        default_pool.clear()
        return cold()

    out = {"first": timed(first, repeats), "cold": timed(cold, repeats)}
    out["cold_stats"] = out["cold"].result[1]
    renderer = Renderer(pvg, device=ctx)
    renderer.render()
    # one edit untimed: the first local edit also builds the solver's window
    # solver (once per solver), which the timed edits would pay unevenly
    region = add_random_region(pvg, rng)
    renderer.render()
    pvg.remove_region(region)
    renderer.render()
    times, iterations = [], []
    for _ in range(max(int(repeats), 1)):
        region = add_random_region(pvg, rng)
        start = time.perf_counter()
        renderer.render()
        times.append(time.perf_counter() - start)
        iterations.append(renderer.last_stats["iterations"])
        pvg.remove_region(region)
        renderer.render()
    out["warm_region"] = Timing(statistics.median(times), min(times))
    out["warm_region_iterations"] = statistics.median(iterations)
    out["renderer"] = renderer
    return out


def stage_times(vectorizer, image, repeats: int) -> dict:
    """Median seconds per stage (:attr:`Vectorizer.timings`, with ``total``) of
    ``repeats`` warm runs of ``vectorizer`` on ``image`` (after one run that
    compiles the size's kernels)."""
    vectorizer.run(image)
    runs = []
    for _ in range(max(int(repeats), 1)):
        vectorizer.run(image)
        runs.append(dict(vectorizer.timings))
    return {k: statistics.median(r.get(k, 0.0) for r in runs) for k in runs[0]}
