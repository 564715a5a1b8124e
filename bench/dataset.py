"""Benchmark of dataset runs (`pvgcl batch`) and of the `.pvg` format, in one run.

Throughput at 1 Mpx, save included, on the same images and the same machine:

- ``pvgcl batch --workers 1`` and ``--workers 2`` (local processes);
- ``--scheduler local`` (a Dask LocalCluster with 2 worker processes);
- a plain shell loop over ``pvgcl vectorize`` (one process per image: the
  peer a user would write), on the first ``--loop`` images.

For each: wall images/s (start-up included) and steady images/s (from the
first finished image to the last), and the peak resident memory of each
worker process.  Then the `.pvg` format on every shared portrait: size
against the photo's PNG (OpenCV, compression 9), base + top FLIP after
save → load (flip-evaluator, the oracle), DC + rPR FLIP of the loaded
file against the in-memory PVG, and save / load times, with version 1
(the old writer, kept for this comparison) in the same run.

Run from the repository root (the machine is shared: compare ratios)::

    python bench/dataset.py [--data ../shared/data] [--copies 2] [--loop 4] [--skip-format]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pvgcl  # noqa: E402
from pvgcl.dataset import vectorize_dataset  # noqa: E402
from pvgcl.io.images import read_image  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data"
MPX_SIDE = 1024


def one_megapixel_set(data: Path, folder: Path, copies: int) -> list:
    """The 1024² shared portraits, ``copies`` times each under distinct names."""
    folder.mkdir(parents=True)
    paths = []
    for source in sorted((data / "portraits").glob("*")):
        if cv2.imread(str(source)).shape[:2] != (MPX_SIDE, MPX_SIDE):
            continue
        for k in range(copies):
            target = folder / f"{source.stem}_{k}{source.suffix}"
            shutil.copy(source, target)
            paths.append(target)
    return paths


def _rates(records, elapsed):
    done = [r for r in records if r.get("status") == "ok"]
    stamps = sorted(r["_t"] for r in done)
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else None
    peaks = {}
    for r in done:
        peaks[r["worker"]] = max(peaks.get(r["worker"], 0), r.get("max_rss_mib", 0))
    return {"images": len(done), "wall_ips": len(done) / elapsed, "steady_ips": steady,
            "worker_peak_mib": sorted(peaks.values()),
            "vectorize_s": np.median([r["timings"]["total"] for r in done]),
            "cpu_s": np.median([r["cpu_s"] for r in done]),
            "save_s": np.median([r["timings"]["save"] for r in done])}


def batch_run(folder: Path, out: Path, **kwargs):
    """A batch run; each report line is stamped with its arrival time."""
    import pvgcl.dataset.report as report
    stamps = []
    original = report.Report.write

    def write(self, record):
        record = dict(record, _t=time.perf_counter())
        stamps.append(record)
        original(self, record)

    report.Report.write = write
    try:
        start = time.perf_counter()
        vectorize_dataset([folder], out, progress=False, **kwargs)
        elapsed = time.perf_counter() - start
    finally:
        report.Report.write = original
    return _rates([r for r in stamps if "input" in r], elapsed)


def shell_loop(paths, out: Path):
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    script = "; ".join(f"{sys.executable} -m pvgcl vectorize {p} -o {out / (p.stem + '.pvg')}"
                       for p in paths)
    start = time.perf_counter()
    subprocess.run(["bash", "-c", script], check=True, env=env, stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - start
    return {"images": len(paths), "wall_ips": len(paths) / elapsed, "steady_ips": None,
            "worker_peak_mib": [], "vectorize_s": None, "save_s": None, "cpu_s": None}


def throughput(args, tmp: Path):
    paths = one_megapixel_set(args.data, tmp / "photos", args.copies)
    rows = {}
    for name, kwargs in (("--workers 1", {"workers": 1}), ("--workers 2", {"workers": 2}),
                         ("--scheduler local (2 workers)", {"scheduler": "local", "workers": 2})):
        print(f"  {name} ...", file=sys.stderr)
        rows[name] = batch_run(tmp / "photos", tmp / name.split()[0].strip("-") / name[-2:],
                               **kwargs)
    print("  shell loop ...", file=sys.stderr)
    rows["shell loop over pvgcl vectorize"] = shell_loop(paths[:args.loop], tmp / "loop")
    base = rows["--workers 1"]["steady_ips"]
    cpu = rows["--workers 2"]["cpu_s"]
    print(f"\n{len(paths)} images of {MPX_SIDE}×{MPX_SIDE}, save included; CPU s per image is "
          f"the worker's process time (all its threads) per image: on an idle machine with "
          f"{os.cpu_count()} cores, {os.cpu_count()} single-threaded workers would do about "
          f"{os.cpu_count() / cpu:.2f} images/s at the --workers 2 CPU cost\n")
    print("| run | images | wall images/s | steady images/s | vs --workers 1 (steady) "
          "| median vectorize s | median save s | CPU s per image | worker peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        steady = r["steady_ips"] or r["wall_ips"]
        fmt = (lambda v: "—" if v is None else f"{v:.3f}")
        print(f"| {name} | {r['images']} | {r['wall_ips']:.2f} | "
              f"{'—' if r['steady_ips'] is None else f'{steady:.2f}'} | "
              f"{steady / base:.2f}× | {fmt(r['vectorize_s'])} | {fmt(r['save_s'])} | "
              f"{fmt(r['cpu_s'])} | "
              f"{', '.join(f'{m:.0f}' for m in r['worker_peak_mib']) or '—'} |")


def flip_mean(ref, test) -> float:
    import flip_evaluator as flip
    _, mean, _ = flip.evaluate(np.ascontiguousarray(ref, np.float32),
                               np.ascontiguousarray(np.clip(test, 0, 1), np.float32),
                               "LDR", inputsRGB=True, applyMagma=False, computeMeanError=True)
    return float(mean)


def _timed(fn, repeat=3):
    """Least CPU time (this process, all threads) of ``repeat`` calls: on a shared
    machine the wall time mostly measures the other users."""
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t)
    return best, result


def format_rows(args, tmp: Path):
    from pvgcl.io import pvgfile
    vec = pvgcl.Vectorizer(device=args.device)
    print("\n| portrait | size | .pvg / PNG | v1 / PNG | FLIP base+top (memory → file) "
          "| FLIP DC+rPR file vs memory | save CPU s (v1) | load CPU s (v1) |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = []
    for source in sorted((args.data / "portraits").glob("*")):
        image = read_image(source)
        pvg = vec.run(image)
        png = len(cv2.imencode(".png", np.rint(image * 255).astype(np.uint8)[:, :, ::-1],
                               [cv2.IMWRITE_PNG_COMPRESSION, 9])[1])
        v2, v1 = tmp / "v2.pvg", tmp / "v1.pvg"
        save_s, _ = _timed(lambda: pvgcl.save(pvg, v2))
        load_s, back = _timed(lambda: pvgcl.load(v2))
        save1_s, _ = _timed(lambda: save_v1(pvgfile, pvg, v1))
        load1_s, _ = _timed(lambda: pvgcl.load(v1))
        r0, r1 = pvgcl.Renderer(pvg, device=vec.ctx), pvgcl.Renderer(back, device=vec.ctx)
        bt0, bt1 = r0.render(levels="base+top"), r1.render(levels="base+top")
        d0, d1 = r0.render(levels="dc+rpr"), r1.render(levels="dc+rpr")
        ratio = v2.stat().st_size / png
        ratios.append(ratio)
        print(f"| {source.name} | {image.shape[1]}×{image.shape[0]} | {ratio:.3f} "
              f"| {v1.stat().st_size / png:.2f} | {100 * flip_mean(image, bt0):.3f} % → "
              f"{100 * flip_mean(image, bt1):.3f} % | {100 * flip_mean(d0, d1):.2f} % "
              f"| {save_s:.3f} ({save1_s:.3f}) | {load_s:.3f} ({load1_s:.3f}) |")
    print(f"\n.pvg / PNG: {min(ratios):.3f}–{max(ratios):.3f} (median {np.median(ratios):.3f})")


def save_v1(pvgfile, pvg, path):
    """The version-1 writer (field potentials quantized 1/4080, row differences,
    deflate), rebuilt from the kept version-1 helpers for this comparison only."""
    import zipfile
    arrays, fields = {}, {}
    for name, field in pvg.fields.items():
        q, mean = pvgfile.encode_field(field.laplacian)
        arrays[f"fields/{name}.npy"] = q
        fields[name] = {"array": f"fields/{name}.npy", "step": pvgfile.FIELD_STEP,
                        "mean": mean.tolist(), "enabled": field.enabled,
                        "coefficient": field.coefficient, "boundary": None}
        if field.boundary is not None:
            arrays[f"fields/{name}_boundary.npy"] = pvgfile.quantize(field.boundary,
                                                                     pvgfile.BOUNDARY_STEP)
            fields[name]["boundary"] = {"array": f"fields/{name}_boundary.npy",
                                        "step": pvgfile.BOUNDARY_STEP}
    manifest = pvgfile.manifest_of(pvg, {})
    manifest.update(version=1, fields=fields)
    manifest.pop("top", None)
    with open(path, "wb") as handle:
        pvgfile.write_zip(handle, json.dumps(manifest), arrays)
    del zipfile


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--copies", type=int, default=2, help="copies of each 1 Mpx portrait")
    parser.add_argument("--loop", type=int, default=4, help="images for the shell loop")
    parser.add_argument("--device", default=None)
    parser.add_argument("--skip-format", action="store_true")
    parser.add_argument("--skip-throughput", action="store_true")
    args = parser.parse_args(argv)
    if not (args.data / "portraits").is_dir():
        print(f"no portraits under {args.data}; pass --data", file=sys.stderr)
        return 1
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} at the start "
          "(shared: compare the rows of one run)")
    if not args.skip_format:
        cv2.setNumThreads(1)  # the format's CPU times as one worker of a batch sees them
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_throughput:
            throughput(args, Path(tmp))
        if not args.skip_format:
            format_rows(args, Path(tmp))
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
