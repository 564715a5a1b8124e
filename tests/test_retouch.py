"""Stage 1 (auto retouch, skin mask) and stage 3 (highlight compensation)."""
import warnings
from pathlib import Path

import numpy as np
import pytest

from pvgcl.errors import InputError
from pvgcl.illumination import highlights
from pvgcl.vectorization.compensate import fit_highlight_strength, highlight_compensated
from pvgcl.vectorization.retouch import auto_retouch, skin_mask

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SKIN = np.array([0.87, 0.66, 0.56], np.float32)
SIZE = 256
BLEMISHES = [(100, 110), (150, 140), (120, 160), (170, 105), (95, 145)]
BLEMISH_RADIUS = 3
BLEMISH_DEPTH = 0.15


def _face():
    """Skin-coloured ellipse with soft shading on a background with a sharp edge."""
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(np.float32)
    image = np.empty((SIZE, SIZE, 3), np.float32)
    image[:] = (0.25, 0.35, 0.55)                     # blue-grey backdrop
    image[:, :40] = (0.05, 0.05, 0.08)                # sharp vertical edge at x = 40
    face = ((yy - 128) / 95) ** 2 + ((xx - 128) / 75) ** 2 <= 1
    shade = (1.0 - 0.1 * (xx - 128) / 75)[face][:, None]
    image[face] = SKIN * shade
    spots = np.zeros((SIZE, SIZE), bool)
    for y, x in BLEMISHES:
        spots |= (yy - y) ** 2 + (xx - x) ** 2 <= BLEMISH_RADIUS ** 2
    with_blemishes = image.copy()
    with_blemishes[spots] -= BLEMISH_DEPTH
    return with_blemishes, image, face, spots


def _blemish_contrast(image, clean, spots):
    return float(np.mean((clean - image)[spots]))


def test_blemishes_removed_and_edges_kept():
    image, clean, face, spots = _face()
    mask = skin_mask(image)
    assert mask.shape == (SIZE, SIZE) and mask.dtype == np.float32
    assert mask[128, 128] == pytest.approx(1.0) and mask[10, 10] == 0
    assert mask[face].mean() > 0.8
    retouched = auto_retouch(image)
    assert retouched.shape == image.shape and retouched.dtype == np.float32
    before = _blemish_contrast(image, clean, spots)
    after = abs(_blemish_contrast(retouched, clean, spots))
    assert before == pytest.approx(BLEMISH_DEPTH, rel=0.05)
    assert after < 0.3 * before, (before, after)
    # Outside the skin nothing moves: the backdrop's sharp edge is untouched.
    outside = ~face & (mask == 0)
    assert np.abs(retouched - image)[outside].max() < 1e-6
    assert np.abs(retouched[:, 38:42] - image[:, 38:42]).max() < 1e-6
    # Inside, the smooth shading survives (no colour shift beyond a few levels).
    interior = mask > 0.99
    assert np.abs(retouched - clean)[interior & ~spots].mean() < 0.01


def test_explicit_mask_and_parsing():
    image, _, face, _ = _face()
    nothing = auto_retouch(image, skin_mask=np.zeros((SIZE, SIZE), np.float32))
    np.testing.assert_array_equal(nothing, image)
    labels = np.zeros((SIZE // 2, SIZE // 2), np.uint8)
    labels[face[::2, ::2]] = 1
    labels[50:56, 45:60] = 4                            # an "eye"
    mask = skin_mask(image, parsing=labels)
    assert mask[128, 128] == pytest.approx(1.0)
    assert mask[100:112, 90:120].max() == 0            # eye and its margin untouched
    retouched = auto_retouch(image, parsing=labels)
    assert np.abs(retouched - image)[100:112, 90:120].max() == 0
    with pytest.raises(InputError, match=r"skin mask must be an H×W array of shape \(256, 256\)"):
        auto_retouch(image, skin_mask=np.zeros((10, 10)))
    with pytest.raises(InputError, match=r"skin mask values must lie in \[0, 1\]"):
        auto_retouch(image, skin_mask=np.full((SIZE, SIZE), 2.0))


def _shiny_face():
    """The synthetic face with a white glare on the cheek, and the glare's centre window."""
    _, clean, _, _ = _face()
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    glare = 0.12 * np.exp(-((yy - 110) ** 2 + (xx - 150) ** 2) / (2 * 6.0 ** 2))
    shiny = np.clip(clean + glare[:, :, None].astype(np.float32), 0, 1)
    return clean, shiny, (slice(104, 117), slice(144, 157))


def test_shine_reduced():
    clean, shiny, centre = _shiny_face()
    retouched = auto_retouch(shiny)
    assert (retouched - clean)[centre].mean() < 0.5 * (shiny - clean)[centre].mean()


def test_highlight_compensation_recovers_eps():
    rng = np.random.default_rng(4)
    retouched = (rng.random((40, 48, 3)) * 0.5).astype(np.float32)
    highlight = (rng.random((40, 48)) * 0.5).astype(np.float32)
    image = (retouched.astype(np.float64) + 0.7 * highlight[:, :, None]).astype(np.float32)
    out, eps = highlight_compensated(image, retouched, highlight)
    assert eps == pytest.approx(0.7, abs=1e-6)
    np.testing.assert_allclose(out, image, atol=1e-6)
    assert out.dtype == np.float32
    assert fit_highlight_strength(image, retouched, np.zeros((40, 48), np.float32)) == 0.0
    with pytest.raises(InputError, match="retouched image has shape"):
        highlight_compensated(image, retouched[:20], highlight)
    with pytest.raises(InputError, match="highlight image has shape"):
        highlight_compensated(image, retouched, highlight[:20])


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data (development data) is absent")
def test_real_portrait_retouch_is_local():
    from pvgcl.io.images import read_image
    image = read_image(DATA / "portraits" / "celebahq_test_0.jpg")
    mask = skin_mask(image, DATA / "parsing" / "celebahq_test_0_pred.png")
    retouched = auto_retouch(image, mask)
    assert np.abs(retouched - image)[mask == 0].max() == 0
    changed = np.abs(retouched - image)[mask > 0.99]
    assert 0 < changed.mean() < 0.03
    out, eps = highlight_compensated(image, retouched, highlights(image))
    assert np.isfinite(eps) and out.shape == image.shape


# -- the fast paths match the straightforward computations ------------------------
def _large_face(scale=4):
    """The synthetic face enlarged so the reduced-resolution paths engage."""
    import cv2
    image, clean, face, spots = _face()
    size = (SIZE * scale, SIZE * scale)
    return cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)


def test_reduced_fill_matches_full_resolution():
    import cv2
    from pvgcl.vectorization import retouch
    image = _large_face()
    holes = np.zeros(image.shape[:2], np.float32)
    holes[400:430, 500:520] = 1.0
    unit = 2.5                                        # σ = 12.5 px: reduced by 3
    fast = retouch._fill_from_surroundings(image, holes, unit)
    weight = 1.0 - holes
    sigma = retouch.BLEMISH_RADIUS * unit
    num = cv2.GaussianBlur(image * weight[:, :, None], (0, 0), sigma)
    den = cv2.GaussianBlur(weight, (0, 0), sigma)[:, :, None]
    exact = image * weight[:, :, None] + num / np.maximum(den, 1e-4) * holes[:, :, None]
    np.testing.assert_array_equal(fast[holes == 0], image[holes == 0])
    assert np.abs(fast - exact).max() < 0.01


def test_mask_helpers_match_reference_implementations():
    import cv2
    from scipy import ndimage
    from pvgcl.vectorization import face_parts, retouch
    rng = np.random.default_rng(3)
    for _ in range(20):
        blobs = rng.random((60, 70)) < rng.uniform(0.2, 0.8)
        np.testing.assert_array_equal(face_parts.fill_holes(blobs),
                                      ndimage.binary_fill_holes(blobs))
    spots = np.zeros((80, 90), bool)
    spots[10:14, 20:24] = True                        # compact
    spots[40, 5:60] = True                            # a line
    spots[60:63, 70:72] = True
    count, labels, stats, _ = cv2.connectedComponentsWithStats(spots.astype(np.uint8), 8)
    side = 2.0 * retouch.BLEMISH_RADIUS + 1.0
    extent = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    compact = (extent <= side) & (stats[:, cv2.CC_STAT_AREA] >= retouch.BLEMISH_FILL * extent ** 2)
    compact[0] = False
    np.testing.assert_array_equal(retouch._compact_spots(spots, 1.0), compact[labels])


def test_bounding_box_crop_changes_nothing(monkeypatch):
    """Retouching only the mask's (grown) bounding box equals retouching the
    frame, up to the reduced guided filter's grid (anchored at the box's
    corner) -- a few 1/1000 at most."""
    from pvgcl.vectorization import retouch
    image, _, _, _ = _face()
    cropped = auto_retouch(image)
    full = (slice(None), slice(None))
    monkeypatch.setattr(retouch, "_support", lambda mask, margin: full)
    whole = auto_retouch(image)
    assert np.abs(cropped - whole).max() < 0.005
    assert np.abs(cropped - whole).mean() < 1e-4


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data (development data) is absent")
def test_fast_retouch_matches_full_resolution_on_a_portrait(monkeypatch):
    """The reduced-resolution layers (guided filter, fill) stay within a few
    thousandths of the full-resolution computation inside the skin."""
    from pvgcl.io.images import read_image
    from pvgcl.vectorization import retouch
    image = read_image(DATA / "portraits" / "celebahq_sample_0.jpg")   # 1024²
    mask = skin_mask(image)
    fast = auto_retouch(image, mask)
    monkeypatch.setattr(retouch, "REDUCTIONS", (1,))
    monkeypatch.setattr(retouch, "BROAD_BLUR_STEP", np.inf)            # no reduced blur
    slow = auto_retouch(image, mask)
    inside = mask > 0
    assert np.abs(fast - slow)[inside].mean() < 0.002
    np.testing.assert_array_equal(fast[~inside], image[~inside])


def test_disk_morphology_by_rectangles_is_exact():
    import cv2
    from pvgcl.filters import disk
    from pvgcl.vectorization import retouch
    rng = np.random.default_rng(5)
    image = (rng.random((90, 110)) * 255).astype(np.uint8)
    for radius in (1.0, 2.2, 5.0, 10.8, 16.4):
        element = disk(radius)
        np.testing.assert_array_equal(retouch._disk_morph(image, radius, dilate=True),
                                      cv2.dilate(image, element))
        np.testing.assert_array_equal(retouch._disk_morph(image, radius, dilate=False),
                                      cv2.erode(image, element))


# -- no grey blotches: colour is kept, only glare and blotches change -----------
def _chroma(image):
    luma = image @ np.array([0.299, 0.587, 0.114], np.float32)
    return np.abs(image - luma[..., None]).sum(axis=-1)


def _saturation(image):
    return (image.max(axis=-1) - image.min(axis=-1)) / np.maximum(image.max(axis=-1), 1e-6)


def test_retouch_keeps_skin_chroma():
    """Shine removal and frequency separation must not desaturate the skin
    (the old Shen-cluster de-shining left grey patches) nor shift its hue."""
    image, clean, face, spots = _face()
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    # Mild, broad sheen and fine grain: neither is glare to grey out.
    sheen = 0.03 * np.exp(-((yy - 128) ** 2 + (xx - 128) ** 2) / (2 * 30.0 ** 2))
    extra = (sheen[..., None] + rng.normal(0, 0.004, (SIZE, SIZE, 1))).astype(np.float32)
    noisy = np.clip(image + extra, 0, 1)
    reference = np.clip(clean + extra, 0, 1)
    mask = skin_mask(noisy)
    retouched = auto_retouch(noisy, skin_mask=mask)
    inside = (mask > 0.99) & ~spots
    before, after = _chroma(noisy)[inside].mean(), _chroma(retouched)[inside].mean()
    assert after == pytest.approx(before, rel=0.03), (before, after)
    sat_before, sat_after = _saturation(noisy)[inside].mean(), _saturation(retouched)[inside].mean()
    assert sat_after == pytest.approx(sat_before, rel=0.03), (sat_before, sat_after)
    # Hue: the mean chromaticity (channel ratios) of the skin stays put.
    ratio = lambda im: (im[inside] / im[inside].sum(axis=1, keepdims=True)).mean(axis=0)
    np.testing.assert_allclose(ratio(retouched), ratio(noisy), atol=0.003)
    # Blemishes are still removed (at least 70 % of their depth) ...
    assert abs(_blemish_contrast(retouched, reference, spots)) < 0.3 * BLEMISH_DEPTH
    # ... and the rest is evened out, not repainted.
    assert np.abs(retouched - noisy)[inside].mean() < 0.01


def test_glare_removed_without_greying():
    """A white glare is removed towards the surrounding skin colour: its
    saturation comes back (an achromatic subtraction of a mis-estimated
    specular term leaves it grey)."""
    clean, shiny, centre = _shiny_face()
    retouched = auto_retouch(shiny)
    clean_sat, shiny_sat = _saturation(clean)[centre].mean(), _saturation(shiny)[centre].mean()
    sat = _saturation(retouched)[centre].mean()
    assert sat - shiny_sat > 0.4 * (clean_sat - shiny_sat), (clean_sat, shiny_sat, sat)
    assert sat < 1.05 * clean_sat                         # and not over-saturated


@pytest.mark.skipif(not (DATA / "retouch_pairs").is_dir(), reason="FFHQR pair is absent")
def test_ffhqr_retouch_moves_towards_the_artist():
    """On the FFHQR pair the automatic retouch stays close to the artist's
    (the old one, with grey de-shining blotches, was at FLIP ≈ 4.5 %), while
    still visibly retouching, and keeps the skin's saturation."""
    flip = pytest.importorskip("flip_evaluator")
    from pvgcl.io.images import read_image
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                   # RGBA composited on white
        artist = read_image(DATA / "retouch_pairs" / "ffhqr_00000_retouched.png")
    raw = read_image(DATA / "retouch_pairs" / "ffhqr_00000_raw.png")
    mask = skin_mask(raw)
    ours = auto_retouch(raw, skin_mask=mask)

    def mean_flip(ref, test):
        return flip.evaluate(np.ascontiguousarray(ref), np.ascontiguousarray(test), "LDR",
                             inputsRGB=True, applyMagma=False, computeMeanError=True)[1]
    # The parser marks eyes, brows and lips, which the retouch leaves alone
    # (as with a full label map), so part of the artist's smoothing near them
    # is not matched: 3.7 % (with or without YuNet) against the artist.
    assert mean_flip(artist, ours) < 0.04
    assert mean_flip(raw, ours) > 0.005                   # it does retouch
    inside = mask > 0.99
    assert _chroma(ours)[inside].mean() == pytest.approx(_chroma(raw)[inside].mean(), rel=0.02)
