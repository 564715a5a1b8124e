"""Built-in benchmark inputs: the astronaut, its perturbed copy, synthetic PVGs.

Everything here comes with the installed package (scikit-image's astronaut,
:mod:`pvgcl.solver.synthetic`, numpy's seeded PCG64 generator), so
``pvgcl bench`` needs no data folder.
"""
from __future__ import annotations

import numpy as np

#: Seeds of the synthetic inputs (fixed: runs and machines compare alike).
PVG_SEED, PERTURB_SEED, FLIP_PAIR_SEED = 1, 0, 12
#: Regions of the synthetic render benchmark (as ``bench/render.py``).
BENCH_REGIONS = 8


def astronaut(size: int) -> np.ndarray:
    """scikit-image's astronaut (512²) scaled to ``size``², (size, size, 3) float32 in [0, 1]."""
    import cv2
    from skimage import data
    image = data.astronaut()[..., :3]
    interpolation = cv2.INTER_AREA if size <= image.shape[0] else cv2.INTER_CUBIC
    image = cv2.resize(image, (size, size), interpolation=interpolation)
    return image.astype(np.float32) / np.float32(255.0)


def perturbed(image: np.ndarray, seed: int = PERTURB_SEED) -> np.ndarray:
    """A blurred, tinted, noisy copy of ``image`` (the test image of the FLIP timings)."""
    import cv2
    rng = np.random.default_rng(seed)
    out = cv2.GaussianBlur(image, (0, 0), 1.2)
    out = out * np.array([1.04, 0.98, 0.95], np.float32)
    out = out + rng.normal(0.0, 0.02, image.shape).astype(np.float32)
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0), dtype=np.float32)


def flip_pair(size: int = 256, seed: int = FLIP_PAIR_SEED):
    """A reference/test pair made by numpy alone (the FLIP correctness check).

    The reference has smooth colour waves and a sharp-edged disc (so the
    edge and point detectors matter); the test is tinted, its disc moved by
    two pixels, with seeded noise.  numpy's PCG64 stream and these
    operations are the same on every machine, so a known answer holds.

    Returns
    -------
    reference, test : (size, size, 3) float32 in [0, 1]
    """
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size].astype(np.float64) / size
    waves = np.stack([0.5 + 0.35 * np.sin(2 * np.pi * (3 * x + 2 * y)),
                      0.5 + 0.30 * np.cos(2 * np.pi * (1 * x - 4 * y)),
                      0.45 + 0.25 * np.sin(2 * np.pi * (5 * x * y))], -1)

    def disc(shift):
        inside = (x - 0.55 - shift) ** 2 + (y - 0.45) ** 2 < 0.2 ** 2
        return np.where(inside[..., None], [0.9, 0.8, 0.2], 0.0)

    reference = np.clip(waves * 0.8 + disc(0.0), 0, 1)
    test = reference * [1.05, 0.97, 0.92] + disc(2 / size) - disc(0.0)
    test = np.clip(test + rng.normal(0.0, 0.03, test.shape), 0, 1)
    return reference.astype(np.float32), test.astype(np.float32)


def bench_pvg(size: int, seed: int = PVG_SEED):
    """The synthetic render benchmark's PVG: curves, regions, a residual field."""
    from ..solver.synthetic import synthetic_pvg
    return synthetic_pvg(size, size, seed=seed, n_regions=BENCH_REGIONS)
