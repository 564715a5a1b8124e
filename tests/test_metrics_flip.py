"""FLIP on OpenCL against NVIDIA's flip-evaluator (the oracle), plus the
batch interface, masks, ppd and input validation."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from pvgcl.benchmark.peers import flip_evaluator_map
from pvgcl.errors import InputError
from pvgcl.metrics import DEFAULT_PPD, FlipScorer, flip, flip_batch, ppd_from_viewing

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
PORTRAITS = DATA / "portraits"

flip_evaluator = pytest.importorskip("flip_evaluator")


def oracle(reference, test, ppd):
    """flip-evaluator's map and reported mean (the wrapper `pvgcl bench` uses)."""
    assert np.ndim(reference) == 3 and np.shape(reference)[2] == 3
    return flip_evaluator_map(reference, test, ppd)


def assert_matches_oracle(reference, test, ppd):
    ours, mean = flip(reference, test, ppd=ppd)
    theirs, their_mean = oracle(reference, test, ppd)
    diff = np.abs(ours - theirs)
    assert ours.shape == theirs.shape and ours.dtype == np.float32
    assert np.percentile(diff, 99.9) <= 1e-5, np.percentile(diff, 99.9)
    assert diff.max() <= 2e-4, diff.max()
    # Our mean is reduced on the device; compare it with the exact mean of the
    # oracle's map.  flip-evaluator's own mean is a float32 running sum in
    # raster order (off by up to ~1e-4 at 1024²); summing our map that way
    # reproduces it.
    assert abs(mean - theirs.mean(dtype=np.float64)) <= 1e-5, (mean, theirs.mean())
    running = np.cumsum(ours.ravel(), dtype=np.float32)[-1] / np.float32(ours.size)
    assert abs(float(running) - their_mean) <= 1e-5, (running, their_mean)
    return diff


# --------------------------------------------------------------------------
# test images
# --------------------------------------------------------------------------
def _portrait(name: str, size: int) -> np.ndarray:
    if not PORTRAITS.is_dir():
        pytest.skip(f"shared portraits folder {PORTRAITS} is absent")
    from skimage import io
    image = io.imread(PORTRAITS / name)[..., :3]
    h, w = image.shape[:2]
    top, left = max(0, (h - size) // 2), max(0, (w - size) // 2)
    crop = image[top:top + size, left:left + size]
    return crop.astype(np.float32) / np.float32(255.0)


def _perturb(image: np.ndarray, kind: str) -> np.ndarray:
    import cv2
    rng = np.random.default_rng(7)
    if kind == "blur":
        out = cv2.GaussianBlur(image, (0, 0), 1.5)
    elif kind == "jpeg":
        ok, buf = cv2.imencode(".jpg", np.rint(image * 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 25])
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).astype(np.float32) / np.float32(255.0)
    elif kind == "tint":
        out = image * np.array([1.08, 0.97, 0.90], np.float32) + np.float32(0.02)
    elif kind == "noise":
        out = image + rng.normal(0.0, 0.04, image.shape).astype(np.float32)
    else:  # pragma: no cover
        raise ValueError(kind)
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0), dtype=np.float32)


PERTURBATIONS = ("blur", "jpeg", "tint", "noise")


# --------------------------------------------------------------------------
# agreement with the oracle
# --------------------------------------------------------------------------
@pytest.mark.parametrize("ppd", [DEFAULT_PPD, 40.0])
@pytest.mark.parametrize("name", ["celebahq_test_0.jpg", "unsplash_15.png", "grace_hopper.jpg"])
def test_flip_matches_oracle_on_portraits(name, ppd):
    reference = _portrait(name, 320)
    for kind in PERTURBATIONS:
        assert_matches_oracle(reference, _perturb(reference, kind), ppd)


def test_flip_matches_oracle_full_portrait_512():
    reference = _portrait("celebahq_test_1.jpg", 512)
    assert_matches_oracle(reference, _perturb(reference, "jpeg"), DEFAULT_PPD)


@pytest.mark.parametrize("shape", [(1, 1), (2, 3), (37, 53), (5, 300), (300, 5), (129, 97)])
def test_flip_matches_oracle_on_odd_sizes(shape):
    """Sizes that are not multiples of the work-group span, thinner than the
    filters, or a single pixel: clamp-to-edge borders and the row tail."""
    rng = np.random.default_rng(sum(shape))
    a = rng.random(shape + (3,), dtype=np.float32)
    b = np.clip(a + rng.normal(0, 0.1, a.shape).astype(np.float32), 0, 1)
    assert_matches_oracle(a, b, 40.0)


def test_flip_matches_oracle_on_extremes():
    """Black/white, pure primaries and identical images."""
    a = np.zeros((48, 64, 3), np.float32)
    a[:, 16:32] = 1.0
    a[:, 32:40, 1] = 1.0
    a[:, 40:48, 2] = 1.0
    b = a[:, ::-1].copy()
    assert_matches_oracle(a, b, DEFAULT_PPD)
    same, mean = flip(a, a)
    assert mean == 0.0 and not same.any()


@pytest.mark.parametrize("tuning", [dict(vector_width=1, rows=1, inline_vector_ops=False, local_size=64),
                                    dict(vector_width=4, rows=3, inline_vector_ops=False, local_size=8),
                                    dict(vector_width=8, rows=2, inline_vector_ops=True, local_size=4),
                                    dict(vector_width=16, rows=4, inline_vector_ops=True, local_size=16)])
def test_tuning_parameters_do_not_change_the_result(tuning):
    """GPU-style (one pixel per item, vloadN) and CPU-style kernels agree."""
    rng = np.random.default_rng(3)
    a = rng.random((70, 131, 3), dtype=np.float32)
    b = np.clip(a * np.float32(0.9) + np.float32(0.05), 0, 1)
    theirs, their_mean = oracle(a, b, 50.0)
    scorer = FlipScorer(a.shape, ppd=50.0, **tuning)
    ours, mean = scorer.score(a, b)
    assert np.abs(ours - theirs).max() <= 2e-4
    assert abs(mean - their_mean) <= 1e-5


def test_uint8_inputs_are_scaled_by_255():
    rng = np.random.default_rng(5)
    a8 = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    b8 = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    ours, mean = flip(a8, b8)
    ref, ref_mean = flip(a8.astype(np.float32) / np.float32(255), b8.astype(np.float32) / np.float32(255))
    np.testing.assert_array_equal(ours, ref)
    theirs, their_mean = oracle(a8 / np.float32(255), b8 / np.float32(255), DEFAULT_PPD)
    assert abs(mean - their_mean) <= 1e-5


# --------------------------------------------------------------------------
# masks, batches, ppd
# --------------------------------------------------------------------------
def test_mask_restricts_the_mean():
    rng = np.random.default_rng(11)
    a = rng.random((64, 80, 3), dtype=np.float32)
    b = np.clip(a + np.float32(0.1), 0, 1)
    full, full_mean = flip(a, b)
    mask = np.zeros((64, 80), bool)
    mask[10:30, 5:61] = True
    masked, masked_mean = flip(a, b, mask=mask)
    np.testing.assert_array_equal(full, masked)          # the map is unaffected
    assert masked_mean == pytest.approx(float(full[mask].mean(dtype=np.float64)), abs=1e-6)
    assert full_mean == pytest.approx(float(full.mean(dtype=np.float64)), abs=1e-6)
    # 0/1 numbers are accepted as a mask too
    _, numeric_mean = flip(a, b, mask=mask.astype(np.uint8))
    assert numeric_mean == masked_mean


def test_scorer_and_batch_agree_with_flip():
    rng = np.random.default_rng(2)
    pairs = [(rng.random((33, 45, 3), dtype=np.float32), rng.random((33, 45, 3), dtype=np.float32))
             for _ in range(3)]
    scorer = FlipScorer((33, 45), ppd=DEFAULT_PPD, device="cpu")
    batch = flip_batch(pairs)
    for (a, b), (bmap, bmean) in zip(pairs, batch):
        smap, smean = scorer.score(a, b)
        fmap, fmean = flip(a, b)
        np.testing.assert_array_equal(smap, fmap)
        np.testing.assert_array_equal(bmap, fmap)
        assert smean == fmean == bmean
        none_map, mean_only = scorer.score(a, b, return_map=False)
        assert none_map is None and mean_only == smean
    means_only = flip_batch(pairs, return_maps=False)
    assert [m for _, m in means_only] == [m for _, m in batch]
    assert all(m is None for m, _ in means_only)
    assert len(scorer.batch(pairs)) == 3


def test_ppd_from_viewing():
    assert ppd_from_viewing() == pytest.approx(67.020645, abs=1e-5)
    assert DEFAULT_PPD == ppd_from_viewing()
    assert ppd_from_viewing(0.5, 1920, 0.6) == pytest.approx(0.5 * 1920 / 0.6 * math.pi / 180)
    with pytest.raises(InputError, match=re.escape("distance_m must be a finite number > 0, got -1")):
        ppd_from_viewing(distance_m=-1)
    with pytest.raises(InputError, match=re.escape("monitor_width_m must be a finite number > 0, got 0")):
        ppd_from_viewing(monitor_width_m=0)


def test_ppd_changes_the_filters():
    rng = np.random.default_rng(4)
    a = rng.random((40, 40, 3), dtype=np.float32)
    b = np.clip(a + np.float32(0.05), 0, 1)
    assert flip(a, b, ppd=30.0)[1] != flip(a, b, ppd=90.0)[1]


# --------------------------------------------------------------------------
# input validation: exact messages
# --------------------------------------------------------------------------
GOOD = np.zeros((20, 24, 3), np.float32)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((3, 20, 24), np.float32),
     "reference has shape 3×20×24, which looks channels-first (3×H×W); expected H×W×3 — use np.moveaxis(image, 0, -1)"),
    (np.zeros((20, 24), np.float32),
     "reference is a single-channel 20×24 image; expected H×W×3 RGB"),
    (np.zeros((20, 24, 1), np.float32),
     "reference has a single channel (20×24×1); expected H×W×3 RGB"),
    (np.zeros((20, 24, 4), np.float32),
     "reference has 4 channels (20×24×4); expected H×W×3 RGB — drop or composite the alpha channel first"),
    (np.zeros((20, 24, 2), np.float32),
     "reference has 2 channels (20×24×2); expected H×W×3 RGB"),
    (np.zeros((2, 20, 24, 3), np.float32),
     "reference has shape (2, 20, 24, 3); expected H×W×3 RGB"),
    (np.zeros((0, 24, 3), np.float32), "reference is empty (0×24×3)"),
    (np.zeros((20, 24, 3), np.int32),
     "reference has dtype int32; expected uint8 (0–255) or float in [0, 1]"),
    (np.zeros((20, 24, 3), bool),
     "reference has dtype bool; expected uint8 (0–255) or float in [0, 1]"),
    (np.zeros((20, 24, 3), np.uint16),
     "reference has dtype uint16; expected uint8 (0–255) or float in [0, 1]"),
    (np.full((20, 24, 3), np.nan, np.float32), "reference contains NaN or infinite values"),
    (np.full((20, 24, 3), np.inf, np.float64), "reference contains NaN or infinite values"),
    (np.full((20, 24, 3), 255.0, np.float32),
     "reference has values outside [0, 1] (min 255, max 255); float images must be sRGB in [0, 1]"),
    (np.full((20, 24, 3), -0.5, np.float32),
     "reference has values outside [0, 1] (min -0.5, max -0.5); float images must be sRGB in [0, 1]"),
    ("image.png", "reference must be an H×W×3 array, got str"),
    (None, "reference must be an H×W×3 array, got NoneType"),
])
def test_bad_reference_is_rejected(bad, message):
    with pytest.raises(InputError) as info:
        flip(bad, GOOD)
    assert str(info.value) == message


def test_bad_test_image_and_sizes_are_rejected():
    with pytest.raises(InputError) as info:
        flip(GOOD, np.zeros((24, 20, 3), np.float32))
    assert str(info.value) == ("reference is 20×24 but test is 24×20 (H×W); "
                               "the images must have the same size")
    with pytest.raises(InputError) as info:
        flip(GOOD, np.zeros((20, 24), np.float32))
    assert str(info.value) == "test is a single-channel 20×24 image; expected H×W×3 RGB"


def test_bad_masks_and_ppd_are_rejected():
    cases = [
        (dict(mask=np.ones((24, 20), bool)), "mask has shape 24×20 but the images are 20×24 (H×W)"),
        (dict(mask=np.zeros((20, 24), bool)), "mask selects no pixels"),
        (dict(mask=np.array([["a"] * 24] * 20)), "mask has dtype <U1; expected bool"),
        (dict(ppd=0), "ppd must be a finite number > 0, got 0"),
        (dict(ppd=float("nan")), "ppd must be a finite number > 0, got nan"),
        (dict(ppd="67"), "ppd must be a number, got str"),
    ]
    for kwargs, message in cases:
        with pytest.raises(InputError) as info:
            flip(GOOD, GOOD, **kwargs)
        assert str(info.value) == message


def test_scorer_rejects_other_sizes_and_bad_shapes():
    scorer = FlipScorer((20, 24))
    with pytest.raises(InputError) as info:
        scorer.score(np.zeros((10, 24, 3), np.float32), np.zeros((10, 24, 3), np.float32))
    assert str(info.value) == "images are 10×24 but this FlipScorer was made for 20×24"
    with pytest.raises(InputError) as info:
        FlipScorer((20, 24, 4))
    assert str(info.value) == "shape must be (H, W) or (H, W, 3) with H, W > 0, got (20, 24, 4)"
    with pytest.raises(InputError) as info:
        FlipScorer((20, 24), vector_width=3)
    assert str(info.value) == "vector_width must be 1, 4, 8 or 16, got 3"
    with pytest.raises(InputError) as info:
        flip_batch([(GOOD,)])
    assert str(info.value) == "pairs[0] must be a (reference, test) pair"
