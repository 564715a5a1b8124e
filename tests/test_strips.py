"""Row-strip evaluation gives the whole-image result, bit for bit."""
import cv2
import numpy as np
import pytest

from pvgcl.strips import by_strips
from pvgcl.vectorization.curves.sides import gradient_magnitude


@pytest.mark.parametrize("height", [3, 7, 64, 65, 130])
def test_filters_and_per_pixel_chains_on_strips(height):
    rng = np.random.default_rng(height)
    a = rng.random((height, 37, 3), dtype=np.float32)
    b = rng.random((height, 37, 3), dtype=np.float32)

    def chain(x, y):
        blurred = cv2.GaussianBlur(x, (5, 5), 0, borderType=cv2.BORDER_REFLECT)
        return cv2.sqrt(cv2.add(cv2.multiply(blurred, y), 1.0))

    np.testing.assert_array_equal(by_strips(chain, [a, b], halo=2, rows=8), chain(a, b))
    np.testing.assert_array_equal(by_strips(chain, [a, b], halo=2), chain(a, b))


def test_gradient_magnitude_is_the_sobel_norm():
    rng = np.random.default_rng(2)
    img = rng.random((150, 41, 3), dtype=np.float32)
    gx = cv2.Sobel(img.astype(np.float64), cv2.CV_64F, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(img.astype(np.float64), cv2.CV_64F, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    expect = np.sqrt(((gx / 8) ** 2 + (gy / 8) ** 2).sum(axis=2))
    got = gradient_magnitude(img)
    assert got.dtype == np.float32 and got.shape == (150, 41)
    np.testing.assert_allclose(got, expect, rtol=1e-5, atol=1e-6)
