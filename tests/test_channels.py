"""The per-pixel channel reductions (pvgcl.channels) give numpy's values bit for bit."""
import numpy as np
import pytest

from pvgcl.channels import channel_max, channel_mean, channel_range, channel_sum


def _images():
    rng = np.random.default_rng(7)
    for dtype in (np.float32, np.float64):
        for shape in ((37, 53, 3), (64, 64, 3), (5, 7, 4), (9, 11, 1), (3, 4, 2)):
            # signed values of many magnitudes: rounding differs by summation order
            yield (rng.standard_normal(shape) * 10.0 ** rng.integers(-3, 4, shape)).astype(dtype)


@pytest.mark.parametrize("image", list(_images()), ids=lambda a: f"{a.dtype}{a.shape}")
def test_reductions_equal_numpy_bit_for_bit(image):
    np.testing.assert_array_equal(channel_sum(image), image.sum(axis=-1), strict=True)
    np.testing.assert_array_equal(channel_mean(image), image.mean(axis=-1), strict=True)
    np.testing.assert_array_equal(channel_max(image), image.max(axis=-1), strict=True)
    lo, hi = channel_range(image)
    flat = image.reshape(-1, image.shape[-1])
    np.testing.assert_array_equal(lo, flat.min(axis=0), strict=True)
    np.testing.assert_array_equal(hi, flat.max(axis=0), strict=True)


def test_strided_views_and_the_input_left_alone():
    image = np.random.default_rng(1).random((20, 30, 3)).astype(np.float32)
    view = image[::2, 1::3]
    before = image.copy()
    np.testing.assert_array_equal(channel_sum(view), view.sum(axis=-1))
    np.testing.assert_array_equal(channel_range(view)[1], view.reshape(-1, 3).max(axis=0))
    np.testing.assert_array_equal(image, before)


def test_nan_propagates_like_numpy():
    image = np.zeros((4, 5, 3), np.float32)
    image[2, 3, 1] = np.nan
    assert np.isnan(channel_range(image)[0][1]) and np.isnan(channel_range(image)[1][1])
    assert not np.isnan(channel_range(image)[0][0])
    assert np.isnan(channel_sum(image)[2, 3]) and np.isnan(channel_max(image)[2, 3])


def test_channel_range_refuses_what_is_not_an_image():
    with pytest.raises(ValueError):
        channel_range(np.zeros((4, 3)))
    with pytest.raises(ValueError):
        channel_range(np.zeros((0, 4, 3)))


def test_repeat_plane_arithmetic_equals_numpy_broadcasting():
    import cv2
    from pvgcl.channels import repeat_plane
    rng = np.random.default_rng(3)
    image = (rng.standard_normal((30, 41, 3)) * 10.0 ** rng.integers(-3, 3, (30, 41, 3))
             ).astype(np.float32)
    plane = (np.abs(rng.standard_normal((30, 41))) + 0.05).astype(np.float32)
    planes = repeat_plane(plane)
    assert planes.shape == (30, 41, 3) and np.array_equal(planes[:, :, 2], plane)
    np.testing.assert_array_equal(cv2.subtract(image, planes), image - plane[:, :, None])
    np.testing.assert_array_equal(cv2.multiply(image, planes), image * plane[:, :, None])
    np.testing.assert_array_equal(cv2.divide(image, planes), image / plane[:, :, None])
    np.testing.assert_array_equal(cv2.add(image, planes), image + plane[:, :, None])
