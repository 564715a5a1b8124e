"""The side-by-side table of ``pvgcl bench`` and the saved runs it compares.

One column per device (of one run, or of several saved runs with
``--compare``); each value after the first column is followed by its ratio
to the first column's value, ``(r×)`` = this ÷ first.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from .suites import SCHEMA, SCHEMA_VERSION

LABEL_WIDTH, COLUMN_WIDTH = 34, 26
#: Keys every saved run must have (the rest may be absent: suites not run).
REQUIRED_KEYS = ("schema", "schema_version", "pvgcl_version", "date", "devices")
DEVICE_KEYS = ("spec", "name", "vendor", "driver", "compute_units", "global_memory_bytes",
               "status", "correctness")


def load_result(path) -> dict:
    """Read a ``pvgcl bench --json`` file, checking it is one.

    Raises
    ------
    InputError
        Naming the file and what is wrong with it.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{path} is not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise InputError(f"{path} is not a pvgcl bench result (no \"schema\": \"{SCHEMA}\")")
    missing = [k for k in REQUIRED_KEYS if k not in doc]
    if missing:
        raise InputError(f"{path} lacks {', '.join(missing)}")
    if not isinstance(doc["schema_version"], int) or doc["schema_version"] > SCHEMA_VERSION:
        raise InputError(f"{path} has schema_version {doc['schema_version']!r}; this pvgcl reads "
                         f"up to {SCHEMA_VERSION}")
    if not isinstance(doc["devices"], list) or not all(
            isinstance(d, dict) and all(k in d for k in DEVICE_KEYS) for d in doc["devices"]):
        raise InputError(f"{path}: every entry of \"devices\" needs {', '.join(DEVICE_KEYS)}")
    return doc


def _get(row, *keys):
    for key in keys:
        if not isinstance(row, dict) or key not in row:
            return None
        row = row[key]
    return row


def _correctness(row):
    c = row.get("correctness") or {}
    if not c.get("passed"):
        return f"FAILED: {c.get('error') or row.get('error') or 'unknown'}"
    render, flip = c.get("render", {}), c.get("flip", {})
    return (f"passed (render {render.get('max_err', 0) * 255:.3f}/255, FLIP "
            f"{flip.get('max_err', 0):.1e} vs {flip.get('oracle', '?')})")


def _sizes(columns, suite):
    keys = {k for _, row in columns for k in (row.get(suite) or {})}
    return sorted(keys, key=int)


def _union(columns, getter):
    """Keys of a dict over the columns, in the first column's order, then the others'."""
    keys = []
    for _, row in columns:
        for key in getter(row) or {}:
            if key not in keys:
                keys.append(key)
    return keys


def table_rows(columns):
    """``[(label, [value per column], format, ratio?)]``; a label alone is a heading."""
    rows = [("device", None, None, False)]
    info = (("name", "name", "{}"), ("vendor", "vendor", "{}"), ("driver", "driver", "{}"),
            ("OpenCL", "opencl_version", "{}"), ("compute units", "compute_units", "{:d}"))
    for label, key, fmt in info:
        rows.append((label, [row.get(key) for _, row in columns], fmt, fmt != "{}"))
    if any(row.get("compiler_cpu") for _, row in columns):
        rows.append(("compiled for (PoCL repair)", [row.get("compiler_cpu") or "native" for _, row in columns],
                     "{}", False))
    rows.append(("global memory GiB", [_get(row, "global_memory_bytes") and
                                       row["global_memory_bytes"] / 2 ** 30 for _, row in columns],
                 "{:.1f}", True))
    rows.append(("correctness (256²)", [_correctness(row) for _, row in columns], "{}", False))
    rows.append(("copy bandwidth GB/s", [row.get("copy_bandwidth_GBps") for _, row in columns],
                 "{:.1f}", True))
    render = (("cold ms", ("cold_ms",), "{:.1f}"), ("first (empty pool) ms", ("first_ms",), "{:.1f}"),
              ("warm after adding a region ms", ("warm_edit_ms",), "{:.1f}"),
              ("warm / cold", ("warm_edit_ratio",), "{:.2f}"),
              ("PCG iterations (cold)", ("iterations",), "{}"),
              ("ms per V-cycle", ("vcycle_ms",), "{:.2f}"),
              ("MB per iteration (model)", ("bytes_per_iteration",), "{:.0f}"),
              ("effective GB/s", ("effective_GBps",), "{:.1f}"),
              ("% of copy bandwidth", ("bandwidth_pct",), "{:.0f}"),
              ("× faster than spsolve", ("speedup", "spsolve"), "{:.1f}"),
              ("× faster than pyamg", ("speedup", "pyamg"), "{:.1f}"))
    for size in _sizes(columns, "render"):
        rows.append((f"render {size}² (synthetic PVG)", None, None, False))
        rows += _error_row(columns, "render", size)
        for label, keys, fmt in render:
            values = [_get(row, "render", size, *keys) for _, row in columns]
            if keys == ("bytes_per_iteration",):
                values = [v / 1e6 if v is not None else None for v in values]
            rows.append((label, values, fmt, True))
    for size in _sizes(columns, "flip"):
        rows.append((f"FLIP {size}² (astronaut)", None, None, False))
        rows += _error_row(columns, "flip", size)
        for label, keys, fmt in (("ms", ("ms",), "{:.1f}"), ("ms per Mpx", ("ms_per_Mpx",), "{:.1f}"),
                                 ("× faster than flip-evaluator", ("speedup", "flip_evaluator"),
                                  "{:.1f}")):
            rows.append((label, [_get(row, "flip", size, *keys) for _, row in columns], fmt, True))
    for size in _sizes(columns, "vectorize"):
        rows.append((f"vectorize {size}² (astronaut), ms", None, None, False))
        rows += _error_row(columns, "vectorize", size)
        for stage in _union(columns, lambda r: _get(r, "vectorize", size, "stages_ms")):
            rows.append((stage, [_get(row, "vectorize", size, "stages_ms", stage)
                                 for _, row in columns], "{:.1f}", True))
    for size in _sizes(columns, "kernels"):
        rows.append((f"kernels of a cold solve {size}², ms", None, None, False))
        rows += _error_row(columns, "kernels", size)
        rows.append(("all kernels", [_get(row, "kernels", size, "kernel_total_ms")
                                     for _, row in columns], "{:.1f}", True))
        for kernel in _union(columns, lambda r: _get(r, "kernels", size, "top_ms")):
            rows.append((kernel, [_get(row, "kernels", size, "top_ms", kernel)
                                  for _, row in columns], "{:.2f}", True))
    return rows


def _error_row(columns, suite, size):
    errors = [_get(row, suite, size, "error") for _, row in columns]
    return [("error", errors, "{}", False)] if any(errors) else []


def _cell(value, fmt, first, ratio):
    if value is None:
        return "—"
    text = fmt.format(value)
    if ratio and isinstance(value, (int, float)) and isinstance(first, (int, float)) and first:
        text += f" ({value / first:.2f}×)"
    return text


def format_table(columns) -> str:
    """The table of ``columns`` = ``[(heading, device row)]`` as text."""
    width = max([COLUMN_WIDTH] + [len(h) + 2 for h, _ in columns])
    lines = ["".ljust(LABEL_WIDTH) + "".join(h.ljust(width) for h, _ in columns)]
    for label, values, fmt, ratio in table_rows(columns):
        if values is None:
            lines.append(f"-- {label}")
            continue
        cells = [_cell(v, fmt, values[0], ratio and i > 0) for i, v in enumerate(values)]
        # a long text cell (a failure) gets the rest of the line
        lines.append(("  " + label).ljust(LABEL_WIDTH)
                     + "".join(c.ljust(width) if len(c) < width else c + "  " for c in cells).rstrip())
    if len(columns) > 1:
        lines.append("(r×) = this column ÷ the first column")
    return "\n".join(lines)


def header_lines(doc, name=None) -> list:
    """Run, host and peer lines of one result."""
    host = doc.get("host", {})
    load = host.get("load_average") or [[None], [None]]
    prefix = f"{name}: " if name else ""
    lines = [f"{prefix}pvgcl {doc['pvgcl_version']} bench, {doc['date']}; host {host.get('platform', '?')}, "
             f"{host.get('cpus', '?')} CPUs, load average {_fmt_load(load[0])} → {_fmt_load(load[-1])} "
             "(a loaded machine makes times noisy: compare ratios within one run)"]
    peers = doc.get("peers", {})
    timed = []
    for suite in ("render", "flip"):
        for size, entries in sorted((peers.get(suite) or {}).items(), key=lambda kv: int(kv[0])):
            for peer, value in entries.items():
                if isinstance(value, dict) and "time_s" in value:
                    timed.append(f"{peer.replace('_', '-')} {size}² {value['time_s'] * 1e3:.0f} ms")
                elif isinstance(value, str):
                    timed.append(f"{peer} {size}²: {value}")
    if timed:
        lines.append(f"{prefix}peers (host CPU, same run): " + "; ".join(timed))
    for peer, note in (peers.get("absent") or {}).items():
        lines.append(f"{prefix}peer {peer.replace('_', '-')}: {note}")
    return lines


def _fmt_load(value):
    return f"{value[0]:.2f}" if value and isinstance(value[0], (int, float)) else "?"


def run_table(doc) -> str:
    """Header and table of one run."""
    columns = [(f"{row['spec']}", row) for row in doc["devices"]]
    return "\n".join(header_lines(doc) + ["", format_table(columns)])


def compare_table(paths) -> str:
    """Header and table of several saved runs, one column per device of each."""
    docs = [(Path(p).name, load_result(p)) for p in paths]
    columns, lines = [], []
    for name, doc in docs:
        lines += header_lines(doc, name)
        columns += [(f"{name}:{row['spec']}", row) for row in doc["devices"]]
    if not columns:
        raise InputError("the saved runs hold no devices")
    return "\n".join(lines + ["", format_table(columns)])
