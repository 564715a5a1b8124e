"""Per-stage CPU seconds of one portrait, single-threaded as a batch worker runs it.

A ``pvgcl batch`` worker limits every library to its share of the cores
(:mod:`pvgcl.dataset.worker`: BLAS/OpenMP env, ``POCL_MAX_PTHREAD_COUNT``,
``cv2.setNumThreads``).  This benchmark does the same with one thread and
reports CPU time (``time.process_time``: the whole process, PoCL's thread
included), which stays meaningful on a machine loaded by others where wall
times do not: per vectorizer stage, ``save`` and ``load`` of the ``.pvg``.

With ``--baseline DIR`` (another checkout, e.g. ``git worktree add /tmp/base
main``) the same measurement of that code runs too, in alternating
subprocesses (``--rounds``), and the table gives both and their ratio; the
outputs are compared (curve and region counts, fields bit for bit).

Run from the repository root::

    python bench/stage_cpu.py [--baseline DIR] [--rounds 2] [IMAGE ...]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
PORTRAITS = ROOT.parent / "shared" / "data" / "portraits"
DEFAULT_IMAGES = ("unsplash_15.png", "celebahq_sample_0.jpg", "unsplash_117.png")
THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                     "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                                     "POCL_MAX_PTHREAD_COUNT")}

#: What the outputs are compared by.
OUTPUT_KEYS = ("n_curves", "n_regions", "field_hash")


def measure(images, out_dir) -> dict:
    """In this process (threads already limited): stage CPU per image."""
    import time
    import types

    import cv2
    cv2.setNumThreads(1)
    import numpy as np
    import pvgcl
    import pvgcl.vectorization.pipeline as pipeline
    pipeline.time = types.SimpleNamespace(perf_counter=time.process_time)  # stage CPU
    vectorizer = pvgcl.Vectorizer()
    warm = Path(out_dir) / "warm-up.pvg"            # kernels compiled, modules imported
    pvgcl.save(vectorizer.run(images[0]), warm)
    pvgcl.load(warm)
    rows = {}
    for image in images:
        start = time.process_time()
        pvg = vectorizer.run(image)
        vectorized = time.process_time()
        path = Path(out_dir) / (Path(image).name + ".pvg")
        pvgcl.save(pvg, path)
        saved = time.process_time()
        pvgcl.load(path)
        loaded = time.process_time()
        stages = {k: v for k, v in vectorizer.timings.items() if k != "total"}
        rows[Path(image).name] = dict(
            stages, vectorize=vectorized - start, save=saved - vectorized, load=loaded - saved,
            n_curves=len(pvg.curves), n_regions=len(pvg.regions),
            field_hash=hashlib.sha1(b"".join(np.asarray(f.laplacian).tobytes()
                                         for f in pvg.fields.values())).hexdigest())
    return rows


def _run(tree: Path, images, out_dir) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), **THREAD_ENV)
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); "
            "from stage_cpu import measure; "
            "print(json.dumps(measure(sys.argv[3:], sys.argv[2])))")
    done = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), str(out_dir),
                           *images], env=env, cwd=tree, capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("images", nargs="*")
    parser.add_argument("--baseline", type=Path, help="another checkout to measure alongside")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    images = args.images or [str(PORTRAITS / name) for name in DEFAULT_IMAGES]
    trees = {"this": ROOT} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    runs = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name, tree in trees.items():        # alternating: the same load for both
                out = Path(tmp) / name
                out.mkdir(exist_ok=True)
                runs[name].append(_run(tree, images, out))
    print(f"CPU seconds, one thread, median of {args.rounds} rounds; load average "
          f"{os.getloadavg()[0]:.1f} at the end, {os.cpu_count()} cores")
    for image in (Path(i).name for i in images):
        print(f"\n{image}")
        keys = [k for k in runs["this"][0][image] if k not in OUTPUT_KEYS]
        for key in keys:
            line = f"  {key:13s}" + "".join(
                f" {name} {median([r[image][key] for r in rs]):6.3f}" for name, rs in runs.items())
            if args.baseline:
                new = median([r[image][key] for r in runs["this"]])
                old = median([r[image][key] for r in runs["baseline"]])
                line += f"  ratio {new / old:5.2f}" if old > 0 else ""
            print(line)
        if args.baseline:
            same = all(runs["this"][0][image][k] == runs["baseline"][0][image][k]
                       for k in OUTPUT_KEYS)
            print(f"  same curves, regions and field Laplacians as the baseline: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
