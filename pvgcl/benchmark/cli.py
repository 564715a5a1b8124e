"""``pvgcl bench``: compare OpenCL devices side by side.

::

    pvgcl bench [--device all | P:D | gpu | cpu | NAME ...] [--suite render,flip,vectorize,kernels]
                [--sizes 512,1024,2048] [--quick] [--json out.json] [--repeats N] [--no-peers]
    pvgcl bench --compare a.json b.json ...

Errors (a bad or absent device, a bad option value, a file that is not a
saved run) raise :class:`pvgcl.PVGError` with one line; :func:`pvgcl.cli.main`
prints it and exits with status 2.  A device that fails the correctness
check is shown as failing, with why, and not timed; the exit status is then 1.
"""
from __future__ import annotations

import json

from ..errors import InputError
from .suites import (DEFAULT_REPEATS, DEFAULT_SIZES, QUICK_REPEATS, QUICK_SIZES, SUITES, Options,
                     run_benchmark)

#: Image sides ``--sizes`` accepts (pixels).
MIN_SIDE, MAX_SIDE = 64, 8192
#: Exit status when a device failed the correctness check.
EXIT_DEVICE_FAILED = 1


def add_bench_parser(subparsers):
    """Register the ``bench`` sub-command on an argparse sub-parser set."""
    p = subparsers.add_parser(
        "bench", help="benchmark OpenCL devices side by side (render, FLIP, vectorize, kernels)",
        description="Check each device's render and FLIP against exact host results, then time "
                    "renders, FLIP, the vectorizer's stages and the solver's kernels on built-in "
                    "data, with scipy, pyamg and flip-evaluator timed in the same run.")
    p.add_argument("--device", nargs="+", default=None, metavar="D",
                   help="devices to compare: 'all', 'P:D' from `pvgcl devices`, 'gpu', 'cpu' or part "
                        "of a name (default: the default device)")
    p.add_argument("--suite", default=",".join(SUITES),
                   help=f"comma-separated suites among {','.join(SUITES)} (default all)")
    p.add_argument("--sizes", default=None,
                   help="comma-separated image sides in pixels (default "
                        f"{','.join(map(str, DEFAULT_SIZES))}; --quick: {QUICK_SIZES[0]})")
    p.add_argument("--repeats", type=int, default=None,
                   help=f"timed runs per measurement (default {DEFAULT_REPEATS}; --quick: "
                        f"{QUICK_REPEATS})")
    p.add_argument("--quick", action="store_true", help="one size and fewer repeats (under a minute)")
    p.add_argument("--no-peers", dest="peers", action="store_false",
                   help="do not time scipy, pyamg and flip-evaluator")
    p.add_argument("--json", default=None, metavar="FILE", help="write the full results here")
    p.add_argument("--compare", nargs="+", default=None, metavar="JSON",
                   help="print the table of saved runs (from --json) instead of measuring")
    p.set_defaults(func=bench_command)


def parse_suites(text) -> tuple:
    names = tuple(s.strip() for s in str(text).split(",") if s.strip())
    unknown = [s for s in names if s not in SUITES]
    if unknown or not names:
        raise InputError(f"--suite: unknown suite {unknown[0]!r}; choose among {', '.join(SUITES)}"
                         if unknown else f"--suite: name at least one of {', '.join(SUITES)}")
    return tuple(dict.fromkeys(names))


def parse_sizes(text) -> tuple:
    try:
        sizes = tuple(int(s) for s in str(text).split(",") if s.strip())
    except ValueError:
        raise InputError(f"--sizes must be comma-separated integers, got {text!r}") from None
    if not sizes or any(not MIN_SIDE <= s <= MAX_SIDE for s in sizes):
        raise InputError(f"--sizes must be image sides from {MIN_SIDE} to {MAX_SIDE} px, got {text!r}")
    return tuple(dict.fromkeys(sizes))


def resolve_devices(specs) -> list:
    """``[(P:D index, DeviceContext)]`` for the ``--device`` values, without repeats.

    Raises
    ------
    DeviceError
        For a specification that matches no device (one line, naming the
        devices there are).
    """
    from ..device import get_context, list_devices
    rows = list_devices()
    index_of = {dev.int_ptr: index for index, _, dev in rows}
    chosen = {}
    for spec in specs or [None]:
        if spec is not None and str(spec).strip().lower() == "all":
            for index, _, dev in rows:
                chosen.setdefault(index, get_context(dev))
            continue
        ctx = get_context(spec)
        chosen.setdefault(index_of.get(ctx.device.int_ptr, "?"), ctx)
    return list(chosen.items())


def bench_command(args) -> int:
    from .report import compare_table, run_table
    if args.compare:
        print(compare_table(args.compare))
        return 0
    suites = parse_suites(args.suite)
    sizes = parse_sizes(args.sizes) if args.sizes is not None else (
        QUICK_SIZES if args.quick else DEFAULT_SIZES)
    repeats = args.repeats if args.repeats is not None else (
        QUICK_REPEATS if args.quick else DEFAULT_REPEATS)
    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    devices = resolve_devices(args.device)
    options = Options(suites=suites, sizes=sizes, repeats=repeats, peers=args.peers, quick=args.quick)
    doc = run_benchmark(devices, options)
    if args.json:
        from ..io.atomic import atomic_write
        text = json.dumps(doc, indent=1, sort_keys=False).encode()
        atomic_write(args.json, lambda handle: handle.write(text))
    print(run_table(doc))
    return EXIT_DEVICE_FAILED if any(row["status"] != "passed" for row in doc["devices"]) else 0
