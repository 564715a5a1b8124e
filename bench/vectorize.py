"""Benchmark of ``pvgcl vectorize`` on the real portraits (issue #3, stages 5–6).

Reports, per portrait of ``../shared/data/portraits``:

- base+top reconstruction vs the input: mean FLIP (``flip_evaluator``, LDR,
  default 67 ppd), target ≤ 0.3 %, also after a save/load round trip; the
  maximum error;
- base-only render FLIP; DC pixel ratio (target ≤ 5 %); curves; hPR / sPR
  counts (≤ 10 in all);
- per-stage and end-to-end time with a warm :class:`Vectorizer` (kernels
  compiled), at the portrait's size;

then DC + rPR (fine details off) against the FFHQR artist's retouch next to
the raw photo against it, end-to-end timings at 512² and 1024² (median of
``--repeat`` warm runs, per stage), and the peak memory of one 1024² run
(tracemalloc peak of host allocations, device buffer bytes held by the
pipeline, and the process's maxrss).

Run from the repository root::

    python bench/vectorize.py [--data ../shared/data] [--repeat 3] [--quick]
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
import tempfile
import tracemalloc
import warnings
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pvgcl  # noqa: E402
from pvgcl.benchmark.measure import stage_times  # noqa: E402
from pvgcl.io.images import read_image  # noqa: E402
from pvgcl.vectorization import STAGES, Vectorizer  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data"


def flip_mean(ref, test) -> float:
    """flip-evaluator's mean FLIP (default ppd) of ``test`` clamped to [0, 1]."""
    from pvgcl.benchmark.peers import flip_evaluator_map
    from pvgcl.metrics import DEFAULT_PPD
    return flip_evaluator_map(ref, np.clip(test, 0, 1), DEFAULT_PPD)[1]


def renderer_for(pvg, ctx):
    from pvgcl import Renderer
    return Renderer(pvg, device=ctx)


def portrait_rows(vec, data: Path, quick: bool):
    files = sorted((data / "portraits").glob("*"))
    if quick:
        files = files[:3]
    rows = []
    for path in files:
        image = read_image(path)
        vec.run(image)  # warm-up at this size (kernels for its radii compiled)
        t = time.perf_counter()
        pvg, inter = vec.run(image, return_intermediates=True)
        total = time.perf_counter() - t
        r = renderer_for(pvg, vec.ctx)
        base_top = r.render(levels="base+top")
        base = r.render(levels="base")
        with tempfile.TemporaryDirectory() as tmp:
            pvgcl.save(pvg, Path(tmp) / "p.pvg")
            loaded = renderer_for(pvgcl.load(Path(tmp) / "p.pvg"), vec.ctx).render(levels="base+top")
        counts = pvg.counts()
        rows.append({
            "name": path.name, "size": f"{image.shape[1]}×{image.shape[0]}",
            "flip_bt": flip_mean(image, base_top), "flip_file": flip_mean(image, loaded),
            "max_err": float(np.abs(base_top - image).max() * 255),
            "flip_base": flip_mean(image, base), "dc_pct": 100 * float(inter.dirichlet.mean()),
            "curves": counts["dc"], "hpr": counts["hpr"], "spr": counts["spr"], "time": total,
        })
        print(f"  {path.name}: done in {total:.2f} s", file=sys.stderr)
    return rows


def retouch_row(vec, data: Path):
    raw_path = data / "retouch_pairs" / "ffhqr_00000_raw.png"
    art_path = data / "retouch_pairs" / "ffhqr_00000_retouched.png"
    if not raw_path.is_file() or not art_path.is_file():
        return None
    raw = read_image(raw_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # RGBA: composited on white, alpha is opaque on the face
        artist = read_image(art_path)
    auto = renderer_for(vec.run(raw), vec.ctx).render(levels="dc+rpr")
    given = renderer_for(vec.run(raw, retouched=artist), vec.ctx).render(levels="dc+rpr")
    return {"raw_vs_artist": flip_mean(artist, raw), "dcrpr_vs_artist": flip_mean(artist, auto),
            "given_vs_artist": flip_mean(artist, given)}


def timing_rows(vec, data: Path, repeat: int):
    source = read_image(data / "portraits" / "celebahq_sample_0.jpg")
    return {side: stage_times(vec, cv2.resize(source, (side, side), interpolation=cv2.INTER_AREA),
                              repeat)
            for side in (512, 1024)}


def memory_row(vec, data: Path):
    image = read_image(data / "portraits" / "celebahq_sample_0.jpg")
    tracemalloc.start()
    vec.run(image)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    device = sum(buf.nbytes for level in vec.buffers.values() for buf in level.values())
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    return {"host_peak": peak, "device": device, "maxrss": maxrss}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--device", default=None)
    parser.add_argument("--quick", action="store_true", help="three portraits only")
    args = parser.parse_args(argv)
    if not (args.data / "portraits").is_dir():
        print(f"no portraits under {args.data}; pass --data", file=sys.stderr)
        return 1
    vec = Vectorizer(device=args.device)
    print(f"device: {vec.ctx.name}\n")

    rows = portrait_rows(vec, args.data, args.quick)
    print("| portrait | size | FLIP base+top | same after save/load | max err (/255) | FLIP base only "
          "| DC px % | curves | hPR | sPR | time s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['size']} | {100 * r['flip_bt']:.3f} % | {100 * r['flip_file']:.3f} % "
              f"| {r['max_err']:.3f} "
              f"| {100 * r['flip_base']:.2f} % | {r['dc_pct']:.2f} | {r['curves']} | {r['hpr']} "
              f"| {r['spr']} | {r['time']:.2f} |")
    worst = max(r["flip_bt"] for r in rows)
    print(f"\nworst base+top FLIP {100 * worst:.3f} % (target ≤ 0.3 %); "
          f"max DC {max(r['dc_pct'] for r in rows):.2f} % (target ≤ 5 %); "
          f"max PRs {max(r['hpr'] + r['spr'] for r in rows)} (≤ 10)")

    ret = retouch_row(vec, args.data)
    if ret:
        print("\nFFHQR retouch pair (FLIP against the artist's retouch, lower = closer):")
        print(f"  raw photo                            {100 * ret['raw_vs_artist']:.3f} %")
        print(f"  DC + rPR, built-in auto retouch      {100 * ret['dcrpr_vs_artist']:.3f} %")
        print(f"  DC + rPR, artist's retouch as I_r    {100 * ret['given_vs_artist']:.3f} %")

    timings = timing_rows(vec, args.data, args.repeat)
    print(f"\nper-stage time, s (median of {args.repeat} warm runs, celebahq_sample_0 resized):")
    print("| stage | 512² | 1024² |\n|---|---|---|")
    for stage in list(STAGES) + ["total"]:
        print(f"| {stage} | {timings[512].get(stage, 0):.3f} | {timings[1024].get(stage, 0):.3f} |")

    mem = memory_row(vec, args.data)
    print(f"\npeak memory of one 1024² run: host (tracemalloc) {mem['host_peak'] / 2**20:.0f} MiB, "
          f"device buffers held {mem['device'] / 2**20:.0f} MiB, process maxrss "
          f"{mem['maxrss'] / 2**20:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
