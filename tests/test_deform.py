"""Deforming a PVG: known answers, the folding check, errors, the residual model contract."""
import cv2
import numpy as np
import pytest

import pvgcl
from pvgcl.edit import deform, generate_residual, transform
from pvgcl.edit.displacement import handle_displacement
from pvgcl.errors import InputError

from test_regrid import photo_pvg

CORNERS = np.array([[5, 5], [58, 5], [5, 58], [58, 58]], float)


@pytest.fixture(scope="module")
def pvg_and_render():
    pvg, _ = photo_pvg(64)
    pvg.add_region([(20, 20), (40, 20), (40, 40), (20, 40)], laplacian=(5, 5, 5), profile="mesa",
                   kind="highlight", origin={"polygon": [(20, 20), (40, 20), (40, 40), (20, 40)],
                                             "laplacian": (5, 5, 5)})
    square = [(8, 40), (24, 40), (24, 56), (8, 56)]
    pvg.add_region(square, laplacian=(-3, -3, -3), kind="shadow", profile="mesa", delta=2.0,
                   origin={"profile": "mesa", "polygon": square, "laplacian": (-3, -3, -3),
                           "delta": 2.0})
    return pvg, pvgcl.render(pvg)


def test_identity_handles_give_the_same_pvg_exactly(pvg_and_render):
    pvg, render = pvg_and_render
    out = deform(pvg, [[10, 10], [40, 30]], [[10, 10], [40, 30]])
    assert out is not pvg
    for name, field in pvg.fields.items():
        assert np.array_equal(out.fields[name].laplacian, field.laplacian)
        assert np.array_equal(out.fields[name].boundary, field.boundary)
    assert all(np.array_equal(a.points, b.points) for a, b in zip(out.curves, pvg.curves))
    assert np.array_equal(pvgcl.render(out), render)


def test_a_translation_by_handles_is_the_translated_render(pvg_and_render):
    pvg, render = pvg_and_render
    before = [c.points.copy() for c in pvg.curves]
    out = deform(pvg, CORNERS, CORNERS + (2, 1))
    # the input is untouched
    assert all(np.array_equal(c.points, p) for c, p in zip(pvg.curves, before))
    for c, p in zip(out.curves, before):
        assert np.allclose(c.points, p + (2, 1), atol=1e-6)
    for a, b in zip(out.regions, pvg.regions):
        assert np.allclose(a.polygon, b.polygon + (2, 1), atol=1e-6)
        assert a.state()[0] == b.state()[0] and np.allclose(a.state()[3], b.state()[3])
        assert a.state()[4] == pytest.approx(b.state()[4])
        assert (a.origin is None) == (b.origin is None)
    assert np.allclose(out.regions[0].origin["polygon"], pvg.regions[0].origin["polygon"] + (2, 1))
    expect = np.roll(render, (1, 2), axis=(0, 1))
    # where the pixel and its source both lie in the handles' hull
    assert np.abs(pvgcl.render(out) - expect)[7:58, 7:58].max() < 0.5 / 255


def test_a_deformed_render_is_the_render_warped(pvg_and_render):
    pvg, render = pvg_and_render
    src = np.array([[32, 32], [20, 20], [44, 44]], float)
    dst = src + [[3, -4], [0, 0], [0, 0]]
    out = deform(pvg, src, dst)
    disp = handle_displacement(pvg.shape, src, dst)
    warped = cv2.remap(render, *disp.inverse_maps(), cv2.INTER_CUBIC,
                       borderMode=cv2.BORDER_REPLICATE)
    assert np.abs(pvgcl.render(out) - warped)[2:-2, 2:-2].max() < 1.0 / 255
    # the handles land on their targets
    assert np.abs(disp.map_points(src) - dst).max() < 0.2


def test_the_displacement_fades_out_away_from_the_handles():
    disp = handle_displacement((200, 200), [[100, 100], [110, 100]], [[100, 95], [110, 95]],
                               radius=30)
    far = disp.map_points(np.array([[10.0, 10.0], [190.0, 150.0], [100.0, 160.0]]))
    assert np.array_equal(far, [[10, 10], [190, 150], [100, 160]])
    assert np.allclose(disp.map_points(np.array([[105.0, 100.0]])), [[105, 95]], atol=0.05)


def test_fine_details_follow_or_are_dropped(pvg_and_render):
    pvg, _ = pvg_and_render
    assert "fine" not in deform(pvg, CORNERS, CORNERS + 1, fine="drop").fields
    with pytest.raises(InputError, match="fine must be one of 'warp', 'drop', got 'keep'"):
        deform(pvg, CORNERS, CORNERS + 1, fine="keep")


def test_a_folding_displacement_is_rejected(pvg_and_render):
    pvg, _ = pvg_and_render
    with pytest.raises(InputError, match=r"the displacement folds near .* \(Jacobian determinant"):
        deform(pvg, [[30, 32], [34, 32]], [[38, 32], [26, 32]])


def test_bad_handles_get_one_clear_error(pvg_and_render):
    pvg, _ = pvg_and_render
    with pytest.raises(InputError) as err:
        deform(pvg, [[1, 1], [2, 2]], [[1, 1]])
    assert str(err.value) == ("source_points has 2 points and target_points 1; "
                              "give one target per source")
    with pytest.raises(InputError) as err:
        deform(pvg, [[1, 1], [70, 2]], [[1, 1], [2, 2]])
    assert str(err.value) == "source_points[1] = (70, 2) lies outside the 64×64 image"
    with pytest.raises(InputError) as err:
        deform(pvg, [[1, 1]], [[1, -3]])
    assert str(err.value) == "target_points[0] = (1, -3) lies outside the 64×64 image"
    with pytest.raises(InputError, match="source_points must be a K×2 array"):
        deform(pvg, [1, 2, 3], [1, 2, 3])
    with pytest.raises(InputError) as err:
        deform(pvg, [[1, 1], [9, 9], [1, 1]], [[1, 1], [9, 9], [2, 1]])
    assert str(err.value) == ("source_points[0] and source_points[2] are the same point (1, 1) "
                              "with different targets")
    # the same handle twice is one handle
    twice = deform(pvg, [[30, 30], [30, 30]], [[31, 30], [31, 30]])
    once = deform(pvg, [[30, 30]], [[31, 30]])
    assert np.array_equal(twice.curves[0].points, once.curves[0].points)
    with pytest.raises(InputError, match="stiffness must be a number ≥ 0, got -1"):
        deform(pvg, [[1, 1]], [[2, 2]], stiffness=-1)


def test_affine_transforms_are_exact_for_translations_and_right_angles(pvg_and_render):
    pvg, render = pvg_and_render
    moved = transform(pvg, [[1, 0, 3], [0, 1, -2]])
    assert np.abs(pvgcl.render(moved) - np.roll(render, (-2, 3), axis=(0, 1)))[3:-3, 4:-4].max() \
        < 0.5 / 255
    turn = cv2.getRotationMatrix2D((31.5, 31.5), 90, 1.0)
    assert np.abs(pvgcl.render(transform(pvg, turn)) - np.rot90(render)).max() < 0.5 / 255
    crop = transform(pvg, [[1, 0, -8], [0, 1, -16]], shape=(32, 40))
    assert crop.shape == (32, 40)
    assert np.abs(pvgcl.render(crop) - render[16:48, 8:48])[2:-2, 2:-2].max() < 0.5 / 255
    with pytest.raises(InputError, match="the affine matrix is singular"):
        transform(pvg, [[1, 1, 0], [1, 1, 0]])


def test_a_mirror_swaps_the_curve_sides(pvg_and_render):
    pvg, render = pvg_and_render
    flip = transform(pvg, [[-1, 0, 63], [0, 1, 0]])
    assert np.array_equal(flip.curves[0].left, pvg.curves[0].right)
    assert np.abs(pvgcl.render(flip, levels="base") - pvgcl.render(pvg, levels="base")[:, ::-1]
                  ).max() < 1.0 / 255


# ------------------------------------------------------------ residual model
def _conv_model(path, in_channels, out_channels, weights):
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper
    w = numpy_helper.from_array(np.asarray(weights, np.float32).reshape(out_channels,
                                                                        in_channels, 1, 1), "w")
    node = helper.make_node("Conv", ["x", "w"], ["y"])
    graph = helper.make_graph(
        [node], "tiny", [helper.make_tensor_value_info("x", TensorProto.FLOAT,
                                                       [1, in_channels, "h", "w"])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, out_channels, "h", "w"])],
        [w])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def test_a_residual_model_gets_the_dc_image_and_gives_rpr(tmp_path, pvg_and_render):
    pvg, _ = pvg_and_render
    model = _conv_model(tmp_path / "half.onnx", 3, 3, 0.5 * np.eye(3))
    out = deform(pvg, CORNERS, CORNERS + 1, residual_model=model)
    dc = pvgcl.render(out, levels="dc")
    assert np.allclose(out.fields["residual"].laplacian, 0.5 * dc, atol=1e-6)


def test_a_four_channel_model_gets_the_masked_curves_and_their_mask(tmp_path, pvg_and_render):
    pvg, _ = pvg_and_render
    pick_mask = np.zeros((3, 4))
    pick_mask[:, 3] = 1.0
    model = _conv_model(tmp_path / "mask.onnx", 4, 3, pick_mask)
    lap = generate_residual(pvg, model)
    mask = pvgcl.rasterize(pvg, "base").mask
    assert np.array_equal(lap[..., 0] > 0.5, mask)


def test_a_residual_model_of_the_wrong_shape_is_one_clear_error(tmp_path, pvg_and_render):
    pvg, _ = pvg_and_render
    with pytest.raises(InputError) as err:
        deform(pvg, CORNERS, CORNERS + 1,
               residual_model=_conv_model(tmp_path / "one.onnx", 3, 1, np.ones(3)))
    assert str(err.value) == "residual model must return 1×3×64×64 (the rPR Laplacian), " \
                             "it returns [1, 1, 64, 64]"
    with pytest.raises(InputError) as err:
        deform(pvg, CORNERS, CORNERS + 1,
               residual_model=_conv_model(tmp_path / "five.onnx", 5, 3, np.ones(15)))
    assert str(err.value) == ("residual model must take one 1×3×H×W (DC image) or 1×4×H×W "
                              "(DC image and mask) input, it takes [[1, 5, 'h', 'w']]")
    with pytest.raises(InputError, match="residual model file .* does not exist"):
        deform(pvg, CORNERS, CORNERS + 1, residual_model=tmp_path / "none.onnx")
