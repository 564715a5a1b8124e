"""The scale path: fields regenerated from their potentials on the render grid."""
import cv2
import numpy as np
import pytest

import pvgcl
from pvgcl.model import HierarchicalPVG
from pvgcl.rasterize import rasterize, rasterize_base, LEFT_SIDE, RIGHT_SIDE
from pvgcl.vectorization.fields import top_fields


def photo_pvg(size=64, seed=0):
    """A PVG whose base + top encodes a smooth random photo exactly (as the vectorizer does)."""
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.random((size, size, 3)).astype(np.float32), (0, 0), 1)
    image = (image - image.min()) / np.ptp(image) * 0.8 + 0.1
    pvg = HierarchicalPVG(size, size)
    pvg.add_curve([(5, 10), (30, 32), (58, 20)], left=(0.9, 0.2, 0.2), right=(0.1, 0.1, 0.7))
    pvg.add_curve([(10, 50), (50, 54)], left=(0.3, 0.8, 0.3), right=(0.6, 0.6, 0.1))
    mask, values = rasterize_base(pvg)
    top_fields(image, 0.5 * image + 0.25, mask, values).add_to(pvg)
    return pvg, image


def lanczos_back_projected(image, factor):
    h, w = image.shape[:2]
    up = cv2.resize(image, (w * factor, h * factor), interpolation=cv2.INTER_LANCZOS4)
    err = image - cv2.resize(up, (w, h), interpolation=cv2.INTER_AREA)
    return up + cv2.resize(err, (w * factor, h * factor), interpolation=cv2.INTER_LANCZOS4)


def test_a_2x_render_is_the_encoded_photo_upsampled():
    pvg, image = photo_pvg()
    render = pvgcl.render(pvg, scale=2)
    expect = np.clip(lanczos_back_projected(image, 2), 0, 1)
    assert render.shape == (128, 128, 3)
    assert np.abs(render - expect).max() < 1.0 / 255
    # the render's 1× grid is still the photo
    assert np.abs(pvgcl.render(pvg) - image).max() < 0.5 / 255


def test_a_half_size_render_is_the_area_average():
    pvg, image = photo_pvg()
    render = pvgcl.render(pvg, scale=0.5)
    expect = cv2.resize(image, (32, 32), interpolation=cv2.INTER_AREA)
    assert np.abs(render - expect).max() < 1.0 / 255


def test_a_colour_edit_of_one_side_shows_on_that_side_only_at_2x():
    pvg, _ = photo_pvg()
    before = rasterize(pvg, scale=2)
    curve = pvg.curves[0]
    curve.set_colors(left=np.clip(curve.left + 0.1, 0, 1))
    after = rasterize(pvg, scale=2)
    _, _, sides = rasterize_base(pvg, 2.0, sides=True)
    change = (after.values - before.values)[..., 1]
    own = rasterize_base(_only(pvg, 0), 2.0, sides=True)[2]
    left_only = (own == LEFT_SIDE) & (sides == LEFT_SIDE)
    right_only = (own == RIGHT_SIDE) & (sides == RIGHT_SIDE)
    assert np.allclose(change[left_only], 0.1, atol=2e-3)
    assert np.abs(change[right_only]).max() < 2e-3


def _only(pvg, index):
    one = HierarchicalPVG(pvg.width, pvg.height)
    c = pvg.curves[index]
    one.add_curve(c.points, c.left, c.right)
    return one


def test_sides_mark_which_chain_claims_a_pixel():
    pvg = HierarchicalPVG(32, 32)
    pvg.add_curve([(2, 16), (29, 16)], left=(0, 0, 0), right=(1, 1, 1))
    mask, values, sides = rasterize_base(pvg, sides=True)
    # walking +x with y down, the left normal (dy, −dx) points to −y: row 15
    assert (sides[15, 3:28] == LEFT_SIDE).all() and (sides[17, 3:28] == RIGHT_SIDE).all()
    assert ((sides > 0) == mask).all()
