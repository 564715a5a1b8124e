"""Time of ``pvgcl.transfer_colors`` on 1024² PVGs (issue 9: ≤ 0.5 s given
both PVGs), next to the raster OMT of the same photos in the same run.

Every ordered pair of the shared portraits that are 1024² is transferred
three times (after one warm-up call, which imports POT and compiles the
kernels); the median and maximum per pair are printed, and the raster OMT
of ``bench/colour_transfer.py`` on the photos once per pair.

Run from the repository root::

    python bench/transfer_time.py [--data ../shared/data]
"""
from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import pvgcl  # noqa: E402
from pvgcl.edit import transfer_colors  # noqa: E402
from pvgcl.io.images import read_image  # noqa: E402
from colour_transfer import raster_omt  # noqa: E402

SIDE = 1024
REPEATS = 3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    args = ap.parse_args(argv)
    photos = {}
    for path in sorted((args.data / "portraits").glob("*")):
        image = read_image(path)
        if image.shape[:2] == (SIDE, SIDE):
            photos[path.name] = image
    if len(photos) < 2:
        print(f"fewer than two {SIDE}² portraits in {args.data / 'portraits'}")
        return 1
    pvgs = {name: pvgcl.vectorize(image) for name, image in photos.items()}
    print(f"{len(pvgs)} portraits of {SIDE}²; load average {os.getloadavg()[0]:.1f}")
    warnings.simplefilter("ignore")          # parts absent from one side are skipped
    transfer_colors(*list(pvgs.values())[:2])
    for a, b in itertools.permutations(pvgs, 2):
        times = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            transfer_colors(pvgs[a], pvgs[b])
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        raster_omt(photos[a], photos[b])
        raster = time.perf_counter() - t0
        print(f"{a} <- {b}: transfer_colors median {statistics.median(times):.3f} s, "
              f"max {max(times):.3f} s; raster OMT {raster:.2f} s "
              f"({raster / statistics.median(times):.0f}× the transfer)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
