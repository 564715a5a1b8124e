"""Benchmark: pvgcl's OpenCL FLIP against NVIDIA's flip-evaluator.

Usage::

    python bench/metrics.py [--sizes 512,1024] [--repeats 5] [--ppd 67.0206] [--device D]
    python bench/metrics.py --agreement      # every shared portrait × 4 perturbations × 2 ppd

For each size, a portrait from ``../shared/data/portraits`` (or scikit-image's
astronaut when that folder is absent) is resized to N×N and compared with a
blurred, noisy, tinted copy.  Both implementations run in this process,
interleaved, ``--repeats`` times each; the medians are reported with their
ratio, the device and the agreement of the two maps.

pvgcl is timed through a :class:`pvgcl.metrics.FlipScorer` made once per size
(``score`` = input checks, two uploads, three launches, download of the map and
the mean), flip-evaluator through ``flip_evaluator.evaluate`` with the map and
the mean as outputs.  Set ``OMP_NUM_THREADS`` to change flip-evaluator's
threads (one thread was faster than the default on a 2-core machine).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data" / "portraits"

from pvgcl.benchmark.data import perturbed  # noqa: E402  (the test image of `pvgcl bench`)
from pvgcl.benchmark.peers import flip_evaluator_map  # noqa: E402


def portrait(size: int) -> np.ndarray:
    import cv2
    from skimage import data, io
    path = DATA / "celebahq_sample_0.jpg"
    image = io.imread(path) if path.is_file() else data.astronaut()
    image = cv2.resize(image[..., :3], (size, size), interpolation=cv2.INTER_AREA)
    return image.astype(np.float32) / np.float32(255.0)


def perturbations(image: np.ndarray):
    """The perturbations of the agreement study: blur, JPEG, tint, noise."""
    import cv2
    rng = np.random.default_rng(1)
    ok, buf = cv2.imencode(".jpg", np.rint(image * 255).astype(np.uint8)[..., ::-1],
                           [cv2.IMWRITE_JPEG_QUALITY, 30])
    jpeg = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32) / np.float32(255.0)
    variants = {
        "blur": cv2.GaussianBlur(image, (0, 0), 2.0),
        "jpeg": jpeg,
        "tint": image * np.array([1.1, 0.97, 0.88], np.float32) + np.float32(0.02),
        "noise": image + rng.normal(0.0, 0.05, image.shape).astype(np.float32),
    }
    return {k: np.ascontiguousarray(np.clip(v, 0.0, 1.0), dtype=np.float32) for k, v in variants.items()}


def agreement(device=None) -> int:
    """Worst-case agreement with flip-evaluator over the shared portraits."""
    import flip_evaluator
    from skimage import io
    from pvgcl.metrics import DEFAULT_PPD, flip

    paths = sorted(DATA.glob("*")) if DATA.is_dir() else []
    if not paths:
        print(f"no portraits in {DATA}")
        return 1
    worst = {"p99.9": 0.0, "max": 0.0, "mean": 0.0, "reported": 0.0, "running": 0.0, "exact": 1.0}
    count = 0
    for path in paths:
        image = io.imread(path)[..., :3].astype(np.float32) / np.float32(255.0)
        for kind, test in perturbations(image).items():
            for ppd in (DEFAULT_PPD, 40.0):
                ours, mean = flip(image, test, ppd=ppd, device=device)
                theirs, their_mean, _ = flip_evaluator.evaluate(
                    image, test, "LDR", applyMagma=False, parameters={"ppd": ppd})
                diff = np.abs(ours - theirs[..., 0])
                # flip-evaluator's mean is a float32 running sum in raster order;
                # compare ours with the exact mean of its map, and its mean with
                # the same running sum over our map.
                running = float(np.cumsum(ours.ravel(), dtype=np.float32)[-1] / np.float32(ours.size))
                row = {"p99.9": float(np.percentile(diff, 99.9)), "max": float(diff.max()),
                       "mean": abs(mean - float(theirs.mean(dtype=np.float64))),
                       "reported": abs(mean - their_mean), "running": abs(running - their_mean),
                       "exact": float(np.mean(diff == 0))}
                worst = {k: (min if k == "exact" else max)(worst[k], row[k]) for k in worst}
                count += 1
                print(f"{path.name:24s} {image.shape[1]}×{image.shape[0]} {kind:5s} ppd {ppd:7.4f}  "
                      f"p99.9 {row['p99.9']:.2e}  max {row['max']:.2e}  bit-equal {row['exact']:.1%}  "
                      f"|Δmean| {row['mean']:.2e} (vs its reported mean {row['reported']:.2e}; "
                      f"running-sum emulation {row['running']:.2e})")
    print(f"worst over {count} pairs: p99.9 |diff| {worst['p99.9']:.2e}, max |diff| "
          f"{worst['max']:.2e}, bit-equal pixels ≥ {worst['exact']:.1%}, |our mean − mean of its map| "
          f"{worst['mean']:.2e}, |our mean − its reported mean| {worst['reported']:.2e}, "
          f"|float32 running mean of our map − its reported mean| {worst['running']:.2e}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="512,1024")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--ppd", type=float, default=None)
    parser.add_argument("--device", default=None)
    parser.add_argument("--agreement", action="store_true",
                        help="only compare the maps on every shared portrait and perturbation")
    args = parser.parse_args(argv)
    if args.agreement:
        return agreement(args.device)

    import flip_evaluator
    from pvgcl.metrics import DEFAULT_PPD, FlipScorer

    ppd = DEFAULT_PPD if args.ppd is None else args.ppd
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        ref = portrait(size)
        test = perturbed(ref)
        t0 = time.perf_counter()
        scorer = FlipScorer(ref.shape, ppd=ppd, device=args.device)
        scorer.score(ref, test)                       # warm-up (first launch)
        setup = time.perf_counter() - t0
        flip_evaluator.evaluate(ref, test, "LDR", applyMagma=False, parameters={"ppd": ppd})

        ours, theirs = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            emap, mean = scorer.score(ref, test)
            ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            oracle, oracle_mean = flip_evaluator_map(ref, test, ppd)
            theirs.append(time.perf_counter() - t)
        diff = np.abs(emap - oracle)
        t_ours, t_theirs = statistics.median(ours), statistics.median(theirs)
        rows.append((size, t_ours, t_theirs))
        print(f"{size}×{size}  ppd {ppd:.4f}  device: {scorer.device_name}")
        print(f"  pvgcl FLIP      median {t_ours * 1e3:8.1f} ms  (set-up + first call {setup:.2f} s)")
        print(f"  flip-evaluator  median {t_theirs * 1e3:8.1f} ms")
        print(f"  speed-up        {t_theirs / t_ours:8.2f}×")
        exact_mean = float(oracle.mean(dtype=np.float64))
        print(f"  agreement       p99.9 |diff| {np.percentile(diff, 99.9):.2e}  max {diff.max():.2e}  "
              f"bit-equal {np.mean(diff == 0):.1%}")
        print(f"  mean            {mean:.7f}; its map's exact mean {exact_mean:.7f} "
              f"(Δ {mean - exact_mean:+.1e}); its reported (float32 running-sum) mean "
              f"{oracle_mean:.7f} (Δ {mean - oracle_mean:+.1e})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
