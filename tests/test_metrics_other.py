"""IS-FLIP, IS-FLIP-ct, histogram matching, SSIM, KL/Hellinger, the magma
map and the ``pvgcl metric`` command, each against an independent check
(scikit-image, flip-evaluator, brute force)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from pvgcl.errors import InputError
from pvgcl.metrics import (apply_magma, hellinger, illumination_difference, is_flip, is_flip_ct,
                           kl_divergence, magma_lut, match_histograms, rgbuv_histogram, ssim)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
PORTRAITS = DATA / "portraits"


@pytest.fixture(scope="module")
def pair():
    """A portrait crop (astronaut when the shared data are absent) and a
    tinted, blurred copy, float32 in [0, 1]."""
    import cv2
    from skimage import data, io
    path = PORTRAITS / "celebahq_test_2.jpg"
    image = io.imread(path) if path.is_file() else data.astronaut()
    image = image[64:64 + 192, 96:96 + 224, :3].astype(np.float32) / np.float32(255)
    other = cv2.GaussianBlur(image, (0, 0), 1.0) * np.array([1.1, 0.95, 0.85], np.float32)
    return image, np.ascontiguousarray(np.clip(other, 0, 1), dtype=np.float32)


def _oracle_flip(a, b, ppd=67.0206450137):
    flip_evaluator = pytest.importorskip("flip_evaluator")
    emap, _, _ = flip_evaluator.evaluate(np.ascontiguousarray(a, np.float32),
                                         np.ascontiguousarray(b, np.float32), "LDR",
                                         applyMagma=False, parameters={"ppd": ppd})
    return emap[..., 0]


def _illumination():
    try:
        from pvgcl.illumination import highlights, shadows
    except ImportError:  # pragma: no cover - only before the module lands
        pytest.skip("pvgcl.illumination is not available")
    return highlights, shadows


# --------------------------------------------------------------------------
# IS-FLIP (Eq. 9) and IS-FLIP-ct (Eq. 10)
# --------------------------------------------------------------------------
def test_is_flip_follows_eq9(pair):
    highlights, shadows = _illumination()
    a, b = pair
    delta_i = (np.abs(highlights(a) - highlights(b)) + np.abs(shadows(a) - shadows(b))) / 2
    expected = delta_i.astype(np.float64) ** (1.0 - _oracle_flip(a, b).astype(np.float64))
    ours, mean = is_flip(a, b)
    assert ours.shape == a.shape[:2] and ours.dtype == np.float32
    np.testing.assert_allclose(ours, expected, atol=2e-4)
    assert mean == pytest.approx(expected.mean(), abs=1e-5)
    np.testing.assert_allclose(illumination_difference(a, b), delta_i, atol=1e-7)
    mask = np.zeros(a.shape[:2], bool)
    mask[50:120, 40:200] = True
    _, masked_mean = is_flip(a, b, mask=mask)
    assert masked_mean == pytest.approx(float(ours[mask].mean(dtype=np.float64)), abs=1e-9)


def test_is_flip_of_identical_images_is_zero(pair):
    a, _ = pair
    emap, mean = is_flip(a, a)
    assert mean == 0.0 and not emap.any()


def test_is_flip_ct_follows_eq10(pair):
    from skimage.exposure import match_histograms as sk_match
    highlights, shadows = _illumination()
    source, result = pair
    reference = np.ascontiguousarray(source[::-1, ::-1, ::-1])   # another colour distribution
    matched = sk_match(source, reference, channel_axis=-1)
    delta_i = (np.abs(highlights(source) - highlights(result))
               + np.abs(shadows(source) - shadows(result))) / 2
    expected = delta_i.astype(np.float64) ** (1.0 - _oracle_flip(matched, result).astype(np.float64))
    ours, mean = is_flip_ct(source, result, reference)
    np.testing.assert_allclose(ours, expected, atol=2e-4)
    assert mean == pytest.approx(expected.mean(), abs=1e-5)


def test_is_flip_ct_accepts_a_reference_of_another_size(pair):
    source, result = pair
    _, mean = is_flip_ct(source, result, np.ascontiguousarray(source[:100, :77]))
    assert 0.0 <= mean <= 1.0
    with pytest.raises(InputError) as info:
        is_flip_ct(source, result[:100], source)
    assert str(info.value) == ("input is 192×224 but result is 100×224 (H×W); "
                               "the images must have the same size")


@pytest.mark.parametrize("dtype", ["float32", "uint8-float", "float64-noise"])
def test_match_histograms_equals_scikit_image(pair, dtype):
    from skimage.exposure import match_histograms as sk_match
    a, b = pair
    if dtype == "uint8-float":       # exact k/255 values: the counting path
        a = np.rint(a * 255).astype(np.uint8).astype(np.float32) / np.float32(255)
        b = np.rint(b * 255).astype(np.uint8).astype(np.float32) / np.float32(255)
    elif dtype == "float64-noise":   # all-distinct values: the sorting path
        rng = np.random.default_rng(0)
        a = np.clip(a + rng.uniform(0, 1e-3, a.shape), 0, 1).astype(np.float32)
        b = b[:150, :180]
    ours = match_histograms(a, b)
    theirs = sk_match(a, b, channel_axis=-1)
    assert ours.dtype == np.float32 and theirs.dtype == np.float32
    np.testing.assert_array_equal(ours, theirs)


def test_match_histograms_of_uint8_equals_matching_scaled_floats(pair):
    from skimage.exposure import match_histograms as sk_match
    a, b = pair
    a8, b8 = np.rint(a * 255).astype(np.uint8), np.rint(b * 255).astype(np.uint8)
    expected = sk_match(a8 / np.float32(255), b8 / np.float32(255), channel_axis=-1)
    np.testing.assert_array_equal(match_histograms(a8, b8), expected)


# --------------------------------------------------------------------------
# SSIM
# --------------------------------------------------------------------------
def test_ssim_equals_scikit_image(pair):
    from skimage.metrics import structural_similarity
    a, b = pair
    theirs, full = structural_similarity(a.astype(np.float64), b.astype(np.float64), channel_axis=-1,
                                         data_range=1.0, gaussian_weights=True, sigma=1.5,
                                         use_sample_covariance=False, full=True)
    smap, mean = ssim(a, b)
    assert abs(mean - theirs) <= 1e-6
    np.testing.assert_allclose(smap, full.mean(axis=2), atol=1e-6)
    assert ssim(a, a)[1] == pytest.approx(1.0, abs=1e-12)


def test_ssim_uint8_and_mask(pair):
    from skimage.metrics import structural_similarity
    a, b = pair
    a8, b8 = np.rint(a * 255).astype(np.uint8), np.rint(b * 255).astype(np.uint8)
    theirs, full = structural_similarity(a8 / 255.0, (b8 / np.float32(255)).astype(np.float64),
                                         channel_axis=-1, data_range=1.0, gaussian_weights=True,
                                         sigma=1.5, use_sample_covariance=False, full=True)
    smap, mean = ssim(a8, b8)
    assert abs(mean - theirs) <= 1e-6
    mask = np.zeros(a.shape[:2], bool)
    mask[:40, :] = True                 # includes border rows, which are excluded
    _, masked = ssim(a8, b8, mask=mask)
    inner = np.zeros_like(mask)
    inner[5:40, 5:-5] = True
    assert masked == pytest.approx(float(full.mean(axis=2)[inner].mean()), abs=1e-6)
    with pytest.raises(InputError) as info:
        ssim(a[:10, :10], b[:10, :10])
    assert str(info.value) == "ssim needs images of at least 11×11 pixels, got 10×10"
    only_border = np.zeros(a.shape[:2], bool)
    only_border[0, :] = True
    with pytest.raises(InputError) as info:
        ssim(a, b, mask=only_border)
    assert str(info.value) == "mask selects no pixels at least 5 pixels from the border"


# --------------------------------------------------------------------------
# RGB-uv histograms, KL and Hellinger
# --------------------------------------------------------------------------
def _brute_force_histogram(image, bins=64):
    """HistoGAN's RGB-uv histogram by a literal loop over pixels and bins."""
    eps, tau = 1e-6, 0.02
    centres = [-3.0 + 6.0 * i / (bins - 1) for i in range(bins)]
    hist = np.zeros((3, bins, bins))
    others = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
    for pixel in image.reshape(-1, 3).astype(np.float64):
        weight = np.sqrt(np.sum(pixel ** 2) + eps)
        for c in range(3):
            c1, c2 = others[c]
            u = np.log(pixel[c] + eps) - np.log(pixel[c1] + eps)
            v = np.log(pixel[c] + eps) - np.log(pixel[c2] + eps)
            ku = np.array([1 / (1 + ((u - t) / tau) ** 2) for t in centres])
            kv = np.array([1 / (1 + ((v - t) / tau) ** 2) for t in centres])
            hist[c] += weight * np.outer(ku, kv)
    return hist / (hist.sum() + eps)


@pytest.mark.parametrize("kind", ["uint8", "float"])
def test_rgbuv_histogram_matches_brute_force(kind):
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (6, 7, 3), dtype=np.uint8)
    image[0, 0] = image[1, 1]                     # repeated colours are grouped
    image[2, 3] = 0                               # black: log(ε)
    if kind == "float":
        image = rng.random((6, 7, 3))
    hist = rgbuv_histogram(image, size=None)
    expected = _brute_force_histogram(image.astype(np.float32) / np.float32(255) if kind == "uint8"
                                      else image.astype(np.float32))
    assert hist.shape == (3, 64, 64)
    np.testing.assert_allclose(hist, expected, rtol=1e-6, atol=1e-12)
    assert hist.sum() == pytest.approx(1.0, abs=1e-5)


def test_rgbuv_histogram_mask_selects_pixels():
    rng = np.random.default_rng(2)
    image = rng.random((8, 9, 3)).astype(np.float32)
    mask = np.zeros((8, 9), bool)
    mask[2:5, 1:7] = True
    np.testing.assert_allclose(rgbuv_histogram(image, mask=mask, size=None),
                               _brute_force_histogram(image[mask]), rtol=1e-6, atol=1e-12)


def test_kl_and_hellinger(pair):
    from pvgcl.metrics.histogram import histogram_hellinger, histogram_kl
    a, b = pair
    assert kl_divergence(a, a) == pytest.approx(0.0, abs=1e-9)
    kl, hd = kl_divergence(a, b), hellinger(a, b)
    assert kl > 0.01 and 0.01 < hd < 1.0
    # From the histograms directly (the definitions in the module notes).
    p, q = rgbuv_histogram(a), rgbuv_histogram(b)
    assert kl == pytest.approx(float(np.sum(p * np.log((p + 1e-10) / (q + 1e-10)))), rel=1e-9)
    assert hd == pytest.approx(float(np.sqrt(0.5 * np.sum((np.sqrt(p) - np.sqrt(q)) ** 2))), rel=1e-9)
    assert histogram_kl(p, q) == kl and histogram_hellinger(p, q) == hd
    assert histogram_hellinger(q, p) == pytest.approx(hd, rel=1e-12)      # symmetric
    assert histogram_hellinger(p, p) == 0.0
    # A stronger colour change moves the histograms further apart.
    c = np.ascontiguousarray(a[..., ::-1])
    assert histogram_hellinger(p, rgbuv_histogram(c)) > hd
    # Images of different sizes can be compared (histograms are normalised).
    assert histogram_hellinger(p, rgbuv_histogram(a[:100, :120])) < hd
    with pytest.raises(InputError) as info:
        kl_divergence(a, b, size=0)
    assert str(info.value) == "size must be a positive integer or None, got 0"


# --------------------------------------------------------------------------
# magma map and the command line
# --------------------------------------------------------------------------
def test_magma_matches_flip_evaluator(pair):
    flip_evaluator = pytest.importorskip("flip_evaluator")
    a, b = pair
    values, _, _ = flip_evaluator.evaluate(a, b, "LDR", applyMagma=False)
    coloured, _, _ = flip_evaluator.evaluate(a, b, "LDR", applyMagma=True)
    ours = apply_magma(values[..., 0])
    assert np.abs(ours - coloured).max() <= 1.0 / 255.0
    lut = magma_lut()
    assert lut.shape == (256, 3) and lut.dtype == np.float32
    assert np.all(np.diff(lut.sum(axis=1)) > 0)                 # magma brightens monotonically


def test_metric_command(tmp_path, pair, capsys):
    from skimage import io
    from pvgcl.metrics.cli import add_metric_parser
    import argparse
    a, b = pair
    ref, test, out = tmp_path / "ref.png", tmp_path / "test.png", tmp_path / "map.png"
    io.imsave(ref, np.rint(a * 255).astype(np.uint8), check_contrast=False)
    io.imsave(test, np.rint(b * 255).astype(np.uint8), check_contrast=False)
    parser = argparse.ArgumentParser(prog="pvgcl")
    add_metric_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["metric", str(ref), str(test), "--metric", "flip,ssim,kl,hellinger,isflip",
                              "--map", str(out), "--ppd", "40"])
    assert args.func(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == ["flip", "ssim", "kl", "hellinger", "isflip"]
    from pvgcl.metrics import flip
    a8, b8 = io.imread(ref), io.imread(test)
    assert float(lines[0].split()[1]) == pytest.approx(flip(a8, b8, ppd=40)[1], abs=1e-6)
    written = io.imread(out)
    assert written.shape == a.shape and written.dtype == np.uint8
    expected = np.rint(apply_magma(flip(a8, b8, ppd=40)[0]) * 255)
    assert np.abs(written.astype(int) - expected).max() <= 1

    bad = parser.parse_args(["metric", str(ref), str(test), "--metric", "flip,psnr"])
    with pytest.raises(InputError) as info:
        bad.func(bad)
    assert str(info.value) == ("unknown metric 'psnr'; choose from flip, isflip, isflip-ct, ssim, "
                               "kl, hellinger")
    nomap = parser.parse_args(["metric", str(ref), str(test), "--metric", "kl", "--map", str(out)])
    with pytest.raises(InputError) as info:
        nomap.func(nomap)
    assert str(info.value) == ("--map needs a metric with a per-pixel map (flip, isflip, "
                               "isflip-ct or ssim)")


def test_metric_command_isflip_ct_with_a_face_mask(tmp_path, pair, capsys):
    import argparse
    from skimage import io
    from pvgcl.metrics import flip, is_flip_ct
    from pvgcl.metrics.cli import FACE_IDS, add_metric_parser
    a, b = (np.rint(np.clip(x, 0, 1) * 255).astype(np.uint8) for x in pair)
    ref, test, colour, labels = (tmp_path / n for n in ("i.png", "j.png", "r.png", "l.png"))
    io.imsave(ref, a, check_contrast=False)
    io.imsave(test, b, check_contrast=False)
    io.imsave(colour, np.ascontiguousarray(a[::-1, ::-1]), check_contrast=False)
    lab = np.zeros(a.shape[:2], np.uint8)
    lab[8:40, 10:50] = 1
    lab[20:30, 20:30] = 13                      # hair inside the box: not face
    io.imsave(labels, lab, check_contrast=False)
    parser = argparse.ArgumentParser(prog="pvgcl")
    add_metric_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["metric", str(ref), str(test), "--metric", "isflip-ct,flip",
                              "--reference", str(colour), "--mask", str(labels)])
    assert args.func(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    a8, b8, r8 = io.imread(ref), io.imread(test), io.imread(colour)
    mask = np.isin(lab, FACE_IDS)
    assert float(lines[0].split()[1]) == pytest.approx(is_flip_ct(a8, b8, r8, mask=mask)[1], abs=1e-6)
    emap, _ = flip(a8, b8)
    assert float(lines[1].split()[1]) == pytest.approx(float(emap[mask].mean()), abs=1e-6)
    noref = parser.parse_args(["metric", str(ref), str(test), "--metric", "isflip-ct"])
    with pytest.raises(InputError) as info:
        noref.func(noref)
    assert str(info.value) == "--metric isflip-ct needs --reference R (the colour reference)"


def test_metric_command_through_main(tmp_path, pair, capsys):
    from skimage import io
    try:
        from pvgcl.cli import main
    except ImportError as exc:  # pragma: no cover - the lead wires the CLI
        pytest.skip(f"pvgcl.cli is not importable: {exc}")
    a, b = pair
    ref, test = tmp_path / "r.png", tmp_path / "t.png"
    io.imsave(ref, np.rint(a * 255).astype(np.uint8), check_contrast=False)
    io.imsave(test, np.rint(b[:100] * 255).astype(np.uint8), check_contrast=False)
    assert main(["metric", str(ref), str(test)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"pvgcl: error: .*r\.png is 224×192 but .*t\.png is 224×100", err)


def test_every_metric_rejects_misuse_with_the_shared_messages(pair):
    a, _ = pair
    chw = np.ascontiguousarray(np.moveaxis(a, -1, 0))
    cases = [
        (lambda: ssim(a, chw), "b has shape 3×192×224, which looks channels-first (3×H×W); "
                               "expected H×W×3 — use np.moveaxis(image, 0, -1)"),
        (lambda: is_flip(a[..., :1], a), "reference has a single channel (192×224×1); expected H×W×3 RGB"),
        (lambda: is_flip_ct(a, a, np.full((9, 9, 3), 2.0)), "reference has values outside [0, 1] "
                                                            "(min 2, max 2); float images must be "
                                                            "sRGB in [0, 1]"),
        (lambda: kl_divergence(a.astype(np.int64), a), "image has dtype int64; expected uint8 (0–255) "
                                                       "or float in [0, 1]"),
        (lambda: hellinger(a, a[..., 0]), "image is a single-channel 192×224 image; expected H×W×3 RGB"),
        (lambda: match_histograms(a, np.full_like(a, np.nan)), "reference contains NaN or infinite values"),
        (lambda: ssim(a, a[:100]), "a is 192×224 but b is 100×224 (H×W); the images must have the same size"),
    ]
    for call, message in cases:
        with pytest.raises(InputError) as info:
            call()
        assert str(info.value) == message
