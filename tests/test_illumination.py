"""Shen & Zheng (2013) highlights/shadows and the OpenCL median filter."""
import numpy as np
import pytest
from scipy import ndimage

from pvgcl.errors import InputError
from pvgcl.filters import median_filter
from pvgcl.illumination import decompose, diffuse, highlights, shadows

COLOUR_A = np.array([0.80, 0.50, 0.40], np.float32)    # I_min 0.40, range 0.40
COLOUR_B = np.array([0.35, 0.55, 0.25], np.float32)    # I_min 0.25 (below ū)


def _two_colour_scene(size=96, peak=0.15):
    """Diffuse two-colour image plus a white Gaussian specular blob on colour A."""
    image = np.empty((size, size, 3), np.float32)
    image[:, : size // 2] = COLOUR_A
    image[:, size // 2:] = COLOUR_B
    yy, xx = np.mgrid[0:size, 0:size]
    blob = peak * np.exp(-((yy - size / 2) ** 2 + (xx - size / 4) ** 2) / (2 * 5.0 ** 2))
    blob[blob < 1e-3] = 0
    return image + blob[:, :, None].astype(np.float32), blob.astype(np.float32)


def test_specular_blob_recovered():
    image, blob = _two_colour_scene()
    s = highlights(image)
    assert s.shape == image.shape[:2] and s.dtype == np.float32
    np.testing.assert_allclose(s, blob, atol=2e-6)
    assert np.abs(s[blob == 0]).max() < 2e-6
    np.testing.assert_allclose(diffuse(image)[:, :48], np.broadcast_to(COLOUR_A, (96, 48, 3)),
                               atol=2e-6)


def test_shadows_are_highlights_of_the_inverse():
    image, blob = _two_colour_scene()
    s = shadows(1.0 - image)
    np.testing.assert_allclose(s, blob, atol=2e-6)
    np.testing.assert_array_equal(shadows(image), highlights(1.0 - image))


def test_flat_image_has_no_highlight():
    assert not highlights(np.full((32, 32, 3), 0.5, np.float32)).any()


def _reference(image):
    """Literal per-pixel transcription of highlights.md steps 1–6 (slow)."""
    h, w, _ = image.shape
    px = image.reshape(-1, 3)
    imin, imax = px.min(1), px.max(1)
    irange = imax - imin
    u = np.float32(imin.mean(dtype=np.float64))
    mask = imin > u
    feat = {}
    for i in np.flatnonzero(mask):
        f = [px[i, c] - imin[i] + u for c in range(3)]
        total = (f[0] + f[1]) + f[2]
        feat[i] = (np.float32(u / total), np.float32((irange[i] + u) / total))
    label = {}
    k = 0
    for i in range(h * w):
        if mask[i] and i not in label:
            c = feat[i]
            for j in range(i, h * w):
                if mask[j] and j not in label:
                    d = np.abs(c[0] - feat[j][0]) + np.abs(c[1] - feat[j][1])
                    if d < np.float32(0.3):
                        label[j] = k
            k += 1
    means = []
    for c in range(k):
        members = [feat[i] for i in label if label[i] == c]
        means.append((np.float32(np.mean([m[0] for m in members], dtype=np.float64)),
                      np.float32(np.mean([m[1] for m in members], dtype=np.float64))))
    for i in label:
        dists = [np.abs(feat[i][0] - m[0]) + np.abs(feat[i][1] - m[1]) for m in means]
        label[i] = int(np.argmin(dists))
    ratio = np.zeros(k, np.float32)
    for c in range(k):
        q = sorted(imax[i] / (irange[i] + np.float32(1e-10)) for i in label
                   if label[i] == c and irange[i] > u)
        if q:
            ratio[c] = q[min(int(np.floor(len(q) * 0.5 + 0.5)), len(q) - 1)]
    s = np.zeros(h * w, np.float32)
    labels = np.full(h * w, -1)
    for i in label:
        s[i] = max(imax[i] - ratio[label[i]] * irange[i], np.float32(0))
        labels[i] = label[i]
    return s.reshape(h, w), labels.reshape(h, w)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_clustering_matches_per_pixel_definition(seed):
    rng = np.random.default_rng(seed)
    # Dark pixels keep ū low so the bright red and grey materials lie far
    # apart in (σ_min, σ_max); a few random colours land in between.
    palette = np.concatenate([[[0.02, 0.02, 0.02], [1.0, 0.4, 0.35], [0.75, 0.75, 0.75]],
                              rng.random((3, 3))]).astype(np.float32)
    choice = rng.choice(6, size=(24, 28), p=[0.45, 0.2, 0.2, 0.05, 0.05, 0.05])
    image = palette[choice] + rng.normal(0, 0.03, (24, 28, 3))
    image += rng.random((24, 28, 1)) ** 8 * 0.3          # sparse white highlights
    image = np.clip(image, 0, 1).astype(np.float32)
    ref_s, ref_labels = _reference(image)
    got = decompose(image)
    assert got.ratios.size >= 2
    np.testing.assert_array_equal(got.labels, ref_labels)
    np.testing.assert_array_equal(got.specular, ref_s)


def test_bad_input():
    with pytest.raises(InputError, match="image has 2 channels"):
        highlights(np.zeros((32, 32, 2)))


# -- median -------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(37, 53), (40, 31, 3), (20, 17, 2), (5, 3)])
def test_median_matches_scipy_exactly(shape):
    rng = np.random.default_rng(sum(shape))
    image = rng.random(shape).astype(np.float32)
    image[1:4, 1:3] = 0.5                      # ties
    for radius in (0, 1, 2, 3, 5, 7, 10):
        size = (2 * radius + 1,) * 2 + ((1,) if len(shape) == 3 else ())
        expected = ndimage.median_filter(image, size=size, mode="nearest")
        got = median_filter(image, radius)
        assert got.dtype == np.float32 and got.shape == image.shape
        np.testing.assert_array_equal(got, expected, err_msg=f"radius {radius}")


def test_median_bad_arguments():
    with pytest.raises(InputError, match="median radius must be in 0…10, not 11"):
        median_filter(np.zeros((8, 8), np.float32), 11)
    with pytest.raises(InputError, match="median radius must be an integer"):
        median_filter(np.zeros((8, 8), np.float32), 1.5)
    with pytest.raises(InputError, match="NaN or infinite"):
        median_filter(np.full((8, 8), np.nan, np.float32), 1)
    with pytest.raises(InputError, match="non-empty H×W or H×W×C real array"):
        median_filter(np.zeros((2, 8, 8, 3), np.float32), 1)


def test_highlights_and_shadows_together_match_the_separate_calls():
    from pvgcl.illumination import highlights, highlights_and_shadows, shadows
    rng = np.random.default_rng(5)
    img = rng.random((40, 50, 3)).astype(np.float32)
    h, s = highlights_and_shadows(img)
    assert np.array_equal(h, highlights(img)) and np.array_equal(s, shadows(img))


def test_one_material_is_one_cluster_as_the_per_pixel_definition():
    """The usual portrait case (one cluster) takes its own shortcuts; the
    result is still the literal definition's."""
    rng = np.random.default_rng(5)
    image = np.float32([0.8, 0.55, 0.45]) * (0.8 + 0.2 * rng.random((24, 28, 1)))
    image = image + rng.random((24, 28, 1)) ** 8 * 0.3
    image = np.clip(image, 0, 1).astype(np.float32)
    ref_s, ref_labels = _reference(image)
    got = decompose(image)
    assert got.ratios.size == 1
    np.testing.assert_array_equal(got.labels, ref_labels)
    np.testing.assert_array_equal(got.specular, ref_s)
