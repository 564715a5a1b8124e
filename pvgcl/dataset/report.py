"""The run's report: ``OUTDIR/report.jsonl`` and the final summary.

Every image of every run appends one JSON line (``input``, ``output``,
``status``, ``error``, stage ``timings``, ``dc_pct``, ``curves``,
``regions``, ``bytes``, ``device``, …); each run ends with one line
``{"summary": {...}}``.  A reader takes the last line per input.  Lines are
written with one ``write`` each, so a killed run leaves at most one partial
last line, which the next run closes before appending.
"""
from __future__ import annotations

import json
import os
import re
import time
from collections import Counter, defaultdict

REPORT_NAME = "report.jsonl"
_SUMMARY_KEYS = ("input", "output", "status", "error", "seconds")
#: How many of the slowest images and error examples the summary lists.
SUMMARY_LIST = 5


class Report:
    """Append-only JSON-lines report in ``out_dir``."""

    def __init__(self, out_dir):
        self.path = os.path.join(out_dir, REPORT_NAME)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
        size = os.fstat(self._fd).st_size
        if size:
            with open(self.path, "rb") as handle:
                handle.seek(size - 1)
                if handle.read(1) != b"\n":  # a line cut by a killed run
                    os.write(self._fd, b"\n")
        self.records: list = []

    def write(self, record: dict) -> None:
        if "status" in record:  # the summary needs these few keys: a 70k-image run stays small
            self.records.append({k: record.get(k) for k in _SUMMARY_KEYS})
        os.write(self._fd, (json.dumps(record, allow_nan=False) + "\n").encode("utf-8"))

    def close(self) -> None:
        os.close(self._fd)


def _group_key(record) -> str:
    # the same problem on different files is one group: drop the file's name
    message = record.get("error") or "unknown error"
    for path in (record.get("input"), record.get("output")):
        if path:
            message = message.replace(path, "<file>").replace(os.path.basename(path), "<file>")
    return re.sub(r"'[^']*<file>[^']*'", "'<file>'", message)


def summarize(records, elapsed: float, **extra) -> dict:
    """Counts by status, images/s (vectorized images per second of the run), the
    slowest images and the errors grouped by message."""
    counts = Counter(r["status"] for r in records)
    done = [r for r in records if r["status"] == "ok"]
    slowest = sorted(done, key=lambda r: r.get("seconds", 0), reverse=True)[:SUMMARY_LIST]
    groups = defaultdict(list)
    for r in records:
        if r["status"] == "failed":
            groups[_group_key(r)].append(r["input"])
    errors = [{"message": m, "count": len(v), "examples": v[:SUMMARY_LIST]}
              for m, v in sorted(groups.items(), key=lambda kv: -len(kv[1]))]
    return {"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "elapsed_s": round(elapsed, 3),
            "counts": {k: counts.get(k, 0) for k in ("ok", "exists", "failed", "skipped")},
            "images_per_s": round(len(done) / elapsed, 4) if elapsed > 0 else None,
            "slowest": [{"input": r["input"], "seconds": r.get("seconds")} for r in slowest],
            "errors": errors, **extra}


def summary_lines(summary: dict) -> list:
    """The summary as the lines ``pvgcl batch`` prints."""
    c = summary["counts"]
    rate = summary["images_per_s"]
    lines = [f"{c['ok']} vectorized, {c['exists']} already done, {c['failed']} failed, "
             f"{c['skipped']} skipped in {summary['elapsed_s']:.1f} s"
             + (f" ({rate:.2f} images/s)" if rate else "")]
    if summary["slowest"]:
        lines.append("slowest: " + ", ".join(f"{os.path.basename(s['input'])} {s['seconds']:.2f} s"
                                             for s in summary["slowest"]))
    for group in summary["errors"]:
        lines.append(f"failed ×{group['count']}: {group['message']} (e.g. {group['examples'][0]})")
    return lines
