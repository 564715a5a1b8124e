"""Light extraction (hPR / sPR): known-answer synthetic lights, limits, insertion."""
import cv2
import numpy as np
import pytest

from pvgcl import HierarchicalPVG, InputError, rasterize
from pvgcl.middle_level import soft_pattern
from pvgcl.solver.reference import reference_solve
from pvgcl.vectorization.regions import MAX_REGIONS, add_regions, extract_regions

SIZE = 128
SKIN = np.array([0.78, 0.58, 0.48], np.float32)
CENTRE = (70, 56)  # (x, y) of the synthetic light
#: Removing the one extracted light recovers the background within this
#: (colour units, largest error over the image; the light's peak is 0.1).
RECOVERY_TOLERANCE = 0.01


def _gaussian(sigma, centre=CENTRE):
    yy, xx = np.mgrid[:SIZE, :SIZE]
    r2 = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2
    return np.exp(-r2 / (2 * sigma ** 2)).astype(np.float32)[..., None]


def _background():
    """Skin with a gentle horizontal shading gradient (a smooth background)."""
    xx = np.arange(SIZE, dtype=np.float32)[None, :, None] / SIZE
    return SKIN * (0.95 + 0.1 * xx) * np.ones((SIZE, 1, 1), np.float32)


def _light_image(spec):
    out = np.zeros((SIZE, SIZE, 3), np.float32)
    pat = soft_pattern(spec.polygon, spec.holes, spec.amplitude, spec.feather, (SIZE, SIZE))
    out[pat.window] += pat.light
    return out


@pytest.mark.parametrize("sigma", [8.0, 14.0])
def test_synthetic_highlight_is_one_region_whose_removal_recovers_the_background(sigma):
    background = _background()
    light = 0.1 * _gaussian(sigma)
    specs = extract_regions(background + light)
    assert [s.kind for s in specs] == ["highlight"]
    g = _light_image(specs[0])
    # near-white light, peak near the truth, and photo − g is the background
    assert np.ptp(specs[0].amplitude) <= 0.1 * specs[0].amplitude.mean()
    assert np.abs(background + light - g - background).max() <= RECOVERY_TOLERANCE


def test_synthetic_shadow_darkens_in_proportion_to_the_skin():
    background = _background()
    image = background * (1 - 0.3 * _gaussian(12.0))
    specs = extract_regions(image)
    assert [s.kind for s in specs] == ["shadow"]
    amp = specs[0].amplitude
    # multiplicative: each channel's drop is in proportion to the skin's colour
    np.testing.assert_allclose(amp / amp.sum(), SKIN / SKIN.sum(), atol=0.01)
    assert np.abs(image - _light_image(specs[0]) - background).max() <= 2 * RECOVERY_TOLERANCE


def test_highlight_on_skin_with_a_clipped_red_channel_is_found():
    # bright skin often clips its red alone; green and blue still show the light
    background = np.clip(_background() * np.float32(1.35), 0, 1)
    assert background[..., 0].min() == 1.0 and background[..., 1].max() < 0.85
    light = 0.1 * _gaussian(10.0)
    image = np.clip(background + light, 0, 1)
    specs = extract_regions(image)
    assert [s.kind for s in specs] == ["highlight"]
    # removing it takes out at least 60 % of the light where it is seen
    g = _light_image(specs[0])
    assert np.abs(image - g - background)[..., 1:].max() <= 0.4 * light.max()


def _linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb(c):
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.maximum(c, 0) ** (1 / 2.4) - 0.055)


def test_shine_added_in_linear_light_is_removed_in_its_own_colour():
    # white light added in linear light raises sRGB's darker channels more:
    # taking out the same in every channel would leave a grey patch
    background = _background()
    image = _srgb(_linear(background) + 0.1 * _gaussian(10.0)).astype(np.float32)
    change = (image - background)[CENTRE[1], CENTRE[0]]
    specs = extract_regions(image)
    assert [s.kind for s in specs] == ["highlight"]
    np.testing.assert_allclose(specs[0].amplitude, change, rtol=0.1)
    assert np.abs(image - _light_image(specs[0]) - background).max() <= 2 * RECOVERY_TOLERANCE


def test_uniform_image_has_no_regions():
    assert extract_regions(np.broadcast_to(SKIN, (SIZE, SIZE, 3)).copy()) == []


def test_support_limits_regions_and_max_regions_is_kept():
    image = _background() + 0.1 * _gaussian(8.0)
    support = np.zeros((SIZE, SIZE), bool)
    support[:, :30] = True          # the light lies outside
    assert extract_regions(image, support=support) == []
    many = _background().copy()
    for x in range(16, SIZE, 32):           # 16 separate lights
        for y in range(16, SIZE, 32):
            many += 0.08 * _gaussian(4.0, (x, y))
    assert len(extract_regions(many)) == MAX_REGIONS
    assert len(extract_regions(many, max_regions=3)) == 3


def test_add_regions_sets_origin_and_unedited_render_is_unchanged():
    image = _background() + 0.1 * _gaussian(10.0)
    specs = extract_regions(image)
    pvg = HierarchicalPVG(SIZE, SIZE)
    pvg.add_curve([(3, 3), (SIZE - 4, 3), (SIZE - 4, SIZE - 4), (3, SIZE - 4), (3, 3)],
                  left=SKIN, right=SKIN, label="skin")
    regions = add_regions(pvg, specs)
    assert regions[0].origin is not None and regions[0].profile == "soft"
    np.testing.assert_array_equal(regions[0].origin["amplitude"], specs[0].amplitude)
    pvg.set_field("residual", np.zeros((SIZE, SIZE, 3), np.float32))

    def solve(levels):
        s = rasterize(pvg, levels)
        return reference_solve(s.mask, s.values, s.laplacian)
    np.testing.assert_allclose(solve("all"), solve("base+top"), atol=1e-6)
    regions[0].scale_laplacian(2.0)   # an edit shows: exactly the light once more
    np.testing.assert_allclose(solve("all") - solve("base+top"), _light_image(specs[0]), atol=1e-5)


@pytest.mark.parametrize("args, message", [
    ((np.zeros((10, 10)),), "H×W×3"),
    ((np.zeros((0, 10, 3), np.float32),), r"non-empty H×W×3 array, got shape \(0, 10, 3\)"),
    ((np.full((10, 10, 3), np.nan),), "finite"),
    ((np.pad(np.full((1, 1, 3), -np.inf), ((4, 5), (4, 5), (0, 0))),), "finite"),
    ((np.zeros((10, 10, 3)), np.zeros((9, 10), bool)), "support mask"),
    ((np.zeros((10, 10, 3)), None, np.zeros((10, 9))), "labels"),
])
def test_bad_inputs(args, message):
    with pytest.raises(InputError, match=message):
        extract_regions(*args)


def test_astronaut_lights(ctx):
    from skimage import data

    from pvgcl.vectorization import Vectorizer

    pvg = Vectorizer(ctx).run(data.astronaut())
    counts = pvg.counts()
    assert 1 <= counts["hpr"] + counts["spr"] <= MAX_REGIONS
    for region in pvg.regions:
        sign = 1 if region.kind == "highlight" else -1
        assert region.profile == "soft" and np.all(sign * region.amplitude > 0)


def test_dark_band_along_the_face_outline_is_no_shadow():
    # a beard or the jaw line: the skin's albedo darker along the support's
    # lower edge; it must not be taken for shade, while shade inside is
    yy, xx = np.mgrid[:SIZE, :SIZE]
    support = (xx - 64) ** 2 + (yy - 60) ** 2 <= 50 ** 2
    depth = cv2.distanceTransform(support.astype(np.uint8), cv2.DIST_L2, 3)
    beard = support & (depth <= 7) & (yy > 75)
    image = _background() * np.where(beard, 0.8, 1.0)[..., None].astype(np.float32)
    assert extract_regions(image, support=support) == []
    shaded = image * (1 - 0.3 * _gaussian(10.0, (64, 50)))
    specs = extract_regions(shaded, support=support)
    assert [s.kind for s in specs] == ["shadow"]
    np.testing.assert_allclose(specs[0].polygon.mean(axis=0), (64, 50), atol=3)



def test_amplitude_fit_is_the_weighted_least_squares_of_profile_and_constant():
    """On a profile window that overlaps part of the fit area, the fit is
    numpy's least squares of ``[m̂, 1]`` (the profile zero off its window)."""
    from pvgcl.vectorization.light_fit import MAX_CHROMA, amplitude_fit, fit_area
    rng = np.random.default_rng(7)
    weight = np.zeros((40, 50), np.float32)
    weight[5:30, 8:45] = rng.random((25, 37), dtype=np.float32)
    m = rng.random((20, 30), dtype=np.float32)
    y0, x0 = 18, 2                    # the window sticks out of the area's box
    full = np.zeros((40, 50), np.float64)
    full[y0:y0 + 20, x0:x0 + 30] = m
    light = np.array([0.3, 0.2, 0.25])
    data = (full[..., None] * light + 0.05 * rng.normal(size=(40, 50, 3))).astype(np.float32)
    amp, left, before = amplitude_fit("highlight", (y0, x0, m), fit_area(data, weight), None)

    root_w = np.sqrt(weight.ravel().astype(np.float64))[:, None]
    target = data.reshape(-1, 3).astype(np.float64) * root_w
    design = np.stack([full.ravel(), np.ones(full.size)], axis=1) * root_w
    coef = np.linalg.lstsq(design, target, rcond=None)[0]
    background = np.linalg.lstsq(design[:, 1:], target, rcond=None)[0]
    mean = coef[0].mean()
    np.testing.assert_allclose(amp, mean + np.clip(coef[0] - mean, -MAX_CHROMA * mean,
                                                   MAX_CHROMA * mean), rtol=1e-9)
    np.testing.assert_allclose([left, before],
                               [((target - design @ coef) ** 2).sum(),
                                ((target - design[:, 1:] @ background) ** 2).sum()], rtol=1e-9)


def test_joint_refit_recovers_the_strengths_of_overlapping_lights():
    """Two overlapping profiles given wrong strengths (as a greedy fit leaves
    them) on a layer that is exactly their sum at the true strengths plus a
    level: the joint refit gives the true strengths."""
    from pvgcl.vectorization.regions import RegionSpec, _refit_jointly
    support = np.ones((SIZE, SIZE), bool)
    broad, small = _gaussian(14.0, (64, 64))[..., 0], _gaussian(4.0, (72, 58))[..., 0]
    layer = 0.08 * broad + 0.15 * small + 0.02

    def kept():
        return [(RegionSpec("highlight", np.zeros((3, 2)), amplitude=np.full(3, a)), m,
                 (slice(0, SIZE), slice(0, SIZE)), 1.0)
                for a, m in ((0.2, small), (0.03, broad))]

    out = _refit_jointly(kept(), layer.astype(np.float32), support, None, 1.0, 0.01)
    np.testing.assert_allclose([k[0].amplitude.mean() for k in out], [0.15, 0.08], rtol=1e-4)
    # lights the layer does not hold are dropped; a light that overlaps no
    # other keeps its own fit
    assert _refit_jointly(kept(), np.zeros((SIZE, SIZE), np.float32), support, None, 1.0,
                          0.01) == []
    alone = _refit_jointly(kept()[:1], np.zeros((SIZE, SIZE), np.float32), support, None, 1.0,
                           0.01)
    np.testing.assert_allclose(alone[0][0].amplitude, 0.2)


def test_nonnegative_least_squares_agrees_with_scipy():
    """The joint refit's solver against scipy's NNLS (the oracle), on
    problems with and without active constraints, and on the profile-like
    positive, correlated columns the refit has."""
    from scipy.optimize import nnls
    from pvgcl.vectorization.light_fit import nonnegative_least_squares
    rng = np.random.default_rng(3)
    active = 0
    for trial in range(200):
        n = int(rng.integers(1, 13))
        design = rng.normal(size=(int(rng.integers(n + 2, 400)), n))
        if trial % 2:
            design = np.abs(design) + rng.uniform(0, 1)
        target = rng.normal(size=design.shape[0]) * rng.uniform(0.1, 10)
        expected = nnls(design, target)[0]
        got = nonnegative_least_squares(design, target)
        assert (got >= 0).all()
        np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-10)
        active += int((expected == 0).sum() > 0) * int((expected > 0).sum() > 0)
    assert active > 20   # the comparison covered mixed active sets
    # an exact non-negative solution is found; a target the columns only
    # oppose gives zero
    design = rng.random((50, 3))
    np.testing.assert_allclose(nonnegative_least_squares(design, design @ [0.5, 0.0, 2.0]),
                               [0.5, 0.0, 2.0], atol=1e-12)
    np.testing.assert_array_equal(nonnegative_least_squares(design, -design.sum(axis=1)),
                                  np.zeros(3))


#: Removing every extracted highlight of a broad light with a small bright
#: one on its flank leaves at most this share of the lights' total (L1, mean
#: over three pairs); the greedy fit alone left 0.18.
OVERLAP_TOLERANCE = 0.17


def test_a_broad_highlight_under_a_small_bright_one_is_removed_with_it():
    skin = np.ones((SIZE, SIZE, 1), np.float32) * SKIN
    errors = []
    for broad, peak, small, bright, offset in ((14, 0.08, 4, 0.15, 10), (12, 0.06, 3, 0.12, 8),
                                               (16, 0.10, 5, 0.15, 12)):
        light = peak * _gaussian(broad, (64, 64)) + bright * _gaussian(small, (64 + offset,
                                                                             64 - offset))
        specs = extract_regions(np.clip(skin + light, 0, 1))
        g = sum((_light_image(s) for s in specs if s.kind == "highlight"),
                np.zeros((SIZE, SIZE, 3), np.float32))
        errors.append(np.abs(g.mean(axis=2) - light[..., 0]).sum() / light.sum())
    assert np.mean(errors) <= OVERLAP_TOLERANCE
