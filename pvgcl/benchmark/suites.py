"""The suites of ``pvgcl bench``: what is measured per device and per size.

:func:`run_benchmark` checks each device (:mod:`.correctness`), then runs
the chosen suites on the devices that passed, with the peers timed once
per size in the same run.  Its result is the JSON document ``--json``
writes (schema in the README, "Device benchmark").
"""
from __future__ import annotations

import datetime
import os
import platform
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from . import correctness, data
from .measure import (copy_bandwidth, device_info, profile_solve, render_timings, stage_times,
                      timed)
from .peers import absent_peers, available, flip_evaluator_map, sparse_peers

SUITES = ("render", "flip", "vectorize", "kernels")
#: JSON document name and version (bump the version when a key changes meaning).
SCHEMA, SCHEMA_VERSION = "pvgcl-bench", 1
DEFAULT_SIZES, QUICK_SIZES = (512, 1024, 2048), (512,)
DEFAULT_REPEATS, QUICK_REPEATS = 5, 3
#: The direct and AMG peers run up to this side: beyond it spsolve takes minutes.
PEER_MAX_SIDE = 1024
#: Heaviest kernels kept per size.
TOP_KERNELS = 6
#: The warm edit of the render suite: seed of the random regions (as
#: ``bench/render.py``, which seeds its PVG and its edits alike).
EDIT_SEED = data.PVG_SEED


@dataclass
class Options:
    """What to run; see ``pvgcl bench --help``."""

    suites: tuple = SUITES
    sizes: tuple = DEFAULT_SIZES
    repeats: int = DEFAULT_REPEATS
    peer_repeats: int = 1
    peers: bool = True
    quick: bool = False


@dataclass
class Progress:
    """Counts phases on a tqdm bar (quiet when stderr is not a terminal)."""

    total: int
    bar: object = field(default=None, repr=False)

    def __post_init__(self):
        from tqdm import tqdm
        self.bar = tqdm(total=self.total, unit="phase", file=sys.stderr, leave=False,
                        disable=not sys.stderr.isatty())

    def start(self, text):
        self.bar.set_description_str(text)

    def done(self):
        self.bar.update(1)

    def close(self):
        self.bar.close()


def device_phases(options: Options) -> int:
    """Progress phases per device: the check, the bandwidth, each suite × size."""
    return 2 + len(options.sizes) * len(options.suites)


def phase_count(options: Options, devices: int) -> int:
    peers = len(options.sizes) * (("render" in options.suites) + ("flip" in options.suites))
    return devices * device_phases(options) + (peers if options.peers else 0)


def run_benchmark(devices, options: Options, render_fn=correctness.device_render,
                  flip_fn=correctness.device_flip) -> dict:
    """Check, then measure, each device; the peers once per size.

    Parameters
    ----------
    devices : list of (spec, DeviceContext)
        ``spec`` is the ``P:D`` index (the column's name).
    options : Options
    render_fn, flip_fn : callables
        The functions the correctness gate checks (see
        :func:`pvgcl.benchmark.correctness.check_device`).

    Returns
    -------
    dict
        The benchmark document (``schema`` … ``devices``).
    """
    from .. import __version__
    load_start = os.getloadavg()
    progress = Progress(phase_count(options, len(devices)))
    try:
        peers = measure_peers(options, progress) if options.peers else {}
        rows = [run_device(spec, ctx, options, peers, progress, render_fn, flip_fn)
                for spec, ctx in devices]
    finally:
        progress.close()
    return {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION, "pvgcl_version": __version__,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "host": {"platform": platform.platform(), "python": platform.python_version(),
                 "cpus": os.cpu_count(), "load_average": [list(load_start), list(os.getloadavg())]},
        "options": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(options).items()},
        "peers": {"absent": absent_peers(), **peers},
        "devices": rows,
    }


def measure_peers(options: Options, progress) -> dict:
    """Host peers per size: ``{"render": {size: {...}}, "flip": {size: {...}}}``."""
    out = {"render": {}, "flip": {}}
    for size in options.sizes:
        key = str(size)
        if "render" in options.suites:
            progress.start(f"peers: sparse solvers {size}²")
            if size <= PEER_MAX_SIDE:
                system = _system(size)
                out["render"][key] = sparse_peers(*system, options.peer_repeats,
                                                  which=("spsolve", "pyamg"))[0]
            else:
                out["render"][key] = {"skipped": f"above {PEER_MAX_SIDE}² (minutes per solve)"}
            progress.done()
        if "flip" in options.suites:
            progress.start(f"peers: flip-evaluator {size}²")
            if available("flip_evaluator"):
                from ..metrics import DEFAULT_PPD
                reference = data.astronaut(size)
                test = data.perturbed(reference)
                flip_evaluator_map(reference, test, DEFAULT_PPD)          # warm-up
                t = timed(lambda: flip_evaluator_map(reference, test, DEFAULT_PPD), options.repeats)
                out["flip"][key] = {"flip_evaluator": {"time_s": t.median, "min_s": t.minimum}}
            progress.done()
    return out


def run_device(spec, ctx, options: Options, peers: dict, progress, render_fn, flip_fn) -> dict:
    """One device's column: info, correctness, then (if it passed) the suites."""
    row = {"spec": spec, **device_info(ctx)}
    progress.start(f"{spec}: correctness")
    row["correctness"] = correctness.check_device(ctx, render_fn, flip_fn)
    progress.done()
    if not row["correctness"]["passed"]:
        row["status"] = "failed"
        row["error"] = row["correctness"]["error"]
        for _ in range(device_phases(options) - 1):     # not timed
            progress.done()
        return row
    row["status"] = "passed"
    progress.start(f"{spec}: copy bandwidth")
    row["copy_bandwidth_GBps"] = copy_bandwidth(ctx)
    progress.done()
    suites = {"render": render_suite, "flip": flip_suite, "vectorize": vectorize_suite,
              "kernels": kernels_suite}
    for name in options.suites:
        row[name] = {}
        for size in options.sizes:
            progress.start(f"{spec}: {name} {size}²")
            try:
                row[name][str(size)] = suites[name](ctx, size, options, peers, row)
            except Exception as exc:  # e.g. out of device memory at 2048²: noted, others go on
                row[name][str(size)] = {"error": correctness.one_line(exc)}
            progress.done()
    return row


_SYSTEMS: dict = {}


def _system(size):
    """(mask, values, f) of the synthetic render benchmark at ``size``² (cached)."""
    if size not in _SYSTEMS:
        from ..rasterize import rasterize
        system = rasterize(data.bench_pvg(size))
        _SYSTEMS[size] = (system.mask, system.values, system.laplacian)
    return _SYSTEMS[size]


def render_suite(ctx, size, options, peers, row) -> dict:
    """Cold, first and warm-after-edit renders, iterations, V-cycle cost, traffic."""
    pvg = data.bench_pvg(size)
    t = render_timings(pvg, ctx, options.repeats, np.random.default_rng(EDIT_SEED))
    t["renderer"].close()
    stats = t["cold_stats"]
    mask, values, f = _system(size)
    prof = profile_solve(ctx, mask, values, f, options.repeats, initial="pullpush")
    per_it, bytes_it = prof["time_per_iteration_s"], prof["bytes_per_iteration"]
    effective = bytes_it / per_it / 1e9 if per_it > 0 else None
    cold = t["cold"].median
    out = {"cold_ms": 1e3 * cold, "cold_min_ms": 1e3 * t["cold"].minimum,
           "first_ms": 1e3 * t["first"].median,
           "warm_edit_ms": 1e3 * t["warm_region"].median,
           "warm_edit_ratio": t["warm_region"].median / cold,
           "iterations": stats["iterations"], "coarse_iterations": stats["coarse_iterations"],
           "warm_edit_iterations": t["warm_region_iterations"],
           "vcycle_ms": 1e3 * per_it, "bytes_per_iteration": bytes_it,
           "effective_GBps": effective,
           "bandwidth_pct": 100 * effective / row["copy_bandwidth_GBps"] if effective else None,
           "dirichlet_ratio": float(mask.mean()), "speedup": {}}
    for name, peer in peers.get("render", {}).get(str(size), {}).items():
        if isinstance(peer, dict) and "time_s" in peer:
            out["speedup"][name] = peer["time_s"] / cold
    return out


def flip_suite(ctx, size, options, peers, row) -> dict:
    """FLIP of the astronaut and its perturbed copy through a :class:`FlipScorer`."""
    from ..metrics import FlipScorer
    reference = data.astronaut(size)
    test = data.perturbed(reference)
    scorer = FlipScorer(reference.shape, device=ctx)
    scorer.score(reference, test)                       # first launch
    t = timed(lambda: scorer.score(reference, test), options.repeats)
    out = {"ms": 1e3 * t.median, "min_ms": 1e3 * t.minimum,
           "ms_per_Mpx": 1e3 * t.median / (size * size / 1e6), "speedup": {}}
    peer = peers.get("flip", {}).get(str(size), {}).get("flip_evaluator")
    if peer:
        out["speedup"]["flip_evaluator"] = peer["time_s"] / t.median
    return out


def vectorize_suite(ctx, size, options, peers, row) -> dict:
    """Per-stage times of :class:`~pvgcl.vectorization.Vectorizer` on the astronaut (ms)."""
    from ..vectorization import Vectorizer
    image = data.astronaut(size)
    times = stage_times(Vectorizer(device=ctx), image, max(1, options.repeats // 2))
    return {"stages_ms": {k: 1e3 * v for k, v in times.items()}}


def kernels_suite(ctx, size, options, peers, row) -> dict:
    """Device times of the heaviest kernels of a cold solve (profiling queue, ms)."""
    mask, values, f = _system(size)
    prof = profile_solve(ctx, mask, values, f, options.repeats)
    heaviest = sorted(prof["per_kernel_s"].items(), key=lambda kv: -kv[1])[:TOP_KERNELS]
    return {"kernel_total_ms": 1e3 * prof["kernel_total_s"], "iterations": prof["iterations"],
            "top_ms": {k: 1e3 * v for k, v in heaviest}}
