"""The vectorization pipeline: top fields, composition, inputs, end to end, CLI."""
import cv2
import numpy as np
import pytest

from pvgcl import HierarchicalPVG, InputError, rasterize
from pvgcl.laplacian import laplacian_numpy
from pvgcl.rasterize import rasterize_base
from pvgcl.solver.reference import reference_solve
from pvgcl.vectorization import MAX_REGIONS, nearest_fill, top_fields, vectorize

#: 0.5/255: the reconstruction must round to the input's 8-bit values.
EXACT = 0.5 / 255
#: Issue #3: base + top vs the input, mean FLIP.
MAX_BASE_TOP_FLIP = 0.003
MAX_DC_RATIO = 0.05


def _solve(pvg, levels):
    s = rasterize(pvg, levels)
    return reference_solve(s.mask, s.values, s.laplacian)


def _synthetic(size=64, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:size, :size] / size
    smooth = np.stack([0.5 + 0.3 * np.sin(3 * xx), 0.4 + 0.3 * yy, 0.3 + 0.2 * xx * yy], axis=2)
    image = np.clip(smooth + rng.normal(0, 0.05, smooth.shape), 0, 1).astype(np.float32)
    image_rh = cv2.GaussianBlur(image, (0, 0), 2.0)
    pvg = HierarchicalPVG(size, size)
    pvg.add_curve([(5, 5), (50, 12), (58, 55)], left=(0.9, 0.2, 0.1), right=(0.1, 0.2, 0.9))
    pvg.add_curve([(10, 40), (30, 30), (20, 60)], left=rng.uniform(0, 1, (3, 3)),
                  right=rng.uniform(0, 1, (3, 3)))
    return image, image_rh, pvg


def test_fields_are_the_papers_laplacians_plus_curve_offsets():
    image, image_rh, pvg = _synthetic()
    mask, values = rasterize_base(pvg)
    top = top_fields(image, image_rh, mask, values)
    np.testing.assert_allclose(top.residual, laplacian_numpy(image_rh), atol=1e-5)
    np.testing.assert_allclose(top.fine + top.residual, laplacian_numpy(image), atol=1e-5)
    np.testing.assert_allclose(top.residual_boundary[mask], (image_rh - values)[mask], atol=1e-6)
    np.testing.assert_allclose(top.fine_boundary, image - image_rh, atol=1e-6)


def test_nearest_fill_copies_the_closest_mask_pixel():
    mask = np.zeros((5, 7), bool)
    mask[1, 1] = mask[3, 6] = True
    values = np.zeros((5, 7, 1), np.float32)
    values[1, 1], values[3, 6] = 1.0, 2.0
    filled = nearest_fill(values, mask)[..., 0]
    assert filled[0, 0] == 1.0 and filled[4, 6] == 2.0 and filled[1, 2] == 1.0 and filled[3, 5] == 2.0


def test_nearest_fill_follows_each_mask_when_masks_alternate():
    # the last mask's table is kept: another mask, then the first again, must
    # each fill from their own pixels
    a = np.zeros((5, 7), bool)
    a[1, 1] = True
    b = np.zeros((5, 7), bool)
    b[3, 6] = True
    values = np.arange(35, dtype=np.float32).reshape(5, 7, 1)
    for mask, seed in ((a, (1, 1)), (b, (3, 6)), (a, (1, 1)), (b, (3, 6))):
        filled = nearest_fill(values, mask)[..., 0]
        assert np.all(filled == values[seed][0])
    values[1, 1] = -1.0                            # same mask, new values
    assert np.all(nearest_fill(values, a) == -1.0)


@pytest.mark.parametrize("density", [0.0, 0.003, 0.05, 1.0])
def test_nearest_fill_error_is_the_largest_difference_of_the_fill(density):
    from pvgcl.vectorization.fields import mask_values, nearest_fill_error
    rng = np.random.default_rng(3)
    shape = (150, 70)                      # not a whole number of strips
    mask = rng.random(shape) < density
    values = rng.normal(size=shape + (3,)).astype(np.float32)
    for target in (nearest_fill(values, mask), rng.normal(size=shape + (3,)).astype(np.float32)):
        target = target.copy()
        target[149, 3] += 0.25             # the last strip's row counts too
        expected = cv2.norm(nearest_fill(values, mask), target, cv2.NORM_INF)
        assert nearest_fill_error(mask_values(values, mask), mask, target) == expected
    assert np.array_equal(mask_values(values, mask)[:, 0], values[mask])


def test_base_top_reconstructs_exactly_and_dc_rpr_is_the_retouch():
    image, image_rh, pvg = _synthetic()
    mask, values = rasterize_base(pvg)
    assert mask.any()
    top_fields(image, image_rh, mask, values).add_to(pvg)
    # every pixel, the curve pixels included, is the photo (independent sparse solve)
    assert np.abs(_solve(pvg, "base+top") - image).max() <= EXACT
    assert np.abs(_solve(pvg, "dc+rpr") - image_rh).max() <= EXACT
    # the base level alone keeps the curves' own colours
    np.testing.assert_allclose(_solve(pvg, "base")[mask], values[mask], atol=1e-6)


def test_all_levels_render_the_photo_and_edits_show():
    from pvgcl.vectorization.regions import add_regions, RegionSpec
    image, image_rh, pvg = _synthetic()
    mask, values = rasterize_base(pvg)
    top_fields(image, image_rh, mask, values).add_to(pvg)
    square = np.array([(20, 20), (44, 20), (44, 44), (20, 44)], float)
    add_regions(pvg, [RegionSpec("highlight", square, amplitude=np.full(3, 0.05), feather=4.0)])
    base_top = _solve(pvg, "base+top")
    assert np.abs(_solve(pvg, "all") - base_top).max() <= EXACT
    pvg.regions[0].scale_laplacian(3.0)
    brighter = _solve(pvg, "all") - base_top
    assert brighter[32, 32].min() > 0.02


@pytest.mark.parametrize("bad, message", [
    (np.zeros((8, 8, 3), np.float32), "at least"),
    (np.zeros((32, 32, 3), np.float32) + 2.0, r"\[0, 1\]"),
    (np.zeros((32, 32, 2), np.float32), "channels"),
    (np.full((32, 32, 3), np.nan, np.float32), "NaN"),
    ("/nonexistent/portrait.png", "does not exist"),
    ([[1, 2], [3, 4]], "numpy array or a path"),
])
def test_bad_inputs_are_rejected(bad, message):
    with pytest.raises(InputError, match=message):
        vectorize(bad)


def test_bad_retouch_and_parsing_are_rejected():
    image = np.full((32, 32, 3), 0.5, np.float32)
    with pytest.raises(InputError, match="must match"):
        vectorize(image, retouched=np.zeros((16, 16, 3), np.float32))
    with pytest.raises(InputError, match="label"):
        vectorize(image, parsing=np.full((32, 32), 40, np.uint8))


def _flip(ref, test):
    import flip_evaluator as flip
    _, mean, _ = flip.evaluate(np.ascontiguousarray(ref, np.float32),
                               np.ascontiguousarray(np.clip(test, 0, 1), np.float32),
                               "LDR", inputsRGB=True, applyMagma=False, computeMeanError=True)
    return float(mean)


@pytest.fixture(scope="module")
def astronaut():
    from skimage import data
    # 256² keeps the exact SuperLU reference solves within the time budget.
    return cv2.resize(data.astronaut(), (256, 256), interpolation=cv2.INTER_AREA)


def test_end_to_end_astronaut(astronaut):
    pytest.importorskip("flip_evaluator")
    stages = []
    from pvgcl.vectorization import STAGES, Vectorizer
    vec = Vectorizer(progress=lambda name, fraction: stages.append((name, fraction)))
    pvg, inter = vec.run(astronaut, return_intermediates=True)
    assert [s for s, _ in stages] == list(STAGES)
    assert stages[-1][1] == pytest.approx(1.0)
    assert set(vec.timings) >= set(STAGES) | {"total"}
    counts = pvg.counts()
    assert counts["dc"] > 0
    assert inter.dirichlet.mean() <= MAX_DC_RATIO
    assert pvg.metadata["vectorizer"]["dc_pixel_ratio"] == float(inter.dirichlet.mean())
    assert counts["hpr"] + counts["spr"] <= MAX_REGIONS
    assert counts["fpr"] == counts["rpr"] == 1
    image = inter.image
    base_top = _solve(pvg, "base+top")
    # base + top is the photo, exactly, on and off the curve pixels.
    assert np.abs(base_top - image).max() <= EXACT
    # Unedited, all levels render what base + top does (regions compensated).
    assert np.abs(_solve(pvg, "all") - base_top).max() <= EXACT
    assert set(vec.buffers) == {"base", "top"}
    # uploaded on first lookup, with the run's arrays (planar C×H×W)
    base, top = vec.buffers["base"], vec.buffers["top"]
    assert np.array_equal(base["mask"].get(), inter.dirichlet.astype(np.uint8))
    assert np.array_equal(base["values"].get(), np.moveaxis(inter.values, 2, 0))
    assert np.array_equal(top["residual"].get(), np.moveaxis(inter.fields.residual, 2, 0))
    assert set(top) == {"fine", "residual"}
    # the residual field keeps I_rh itself as its potential (no copy), read-only
    assert pvg.fields["residual"].potential is inter.image_rh
    assert not inter.image_rh.flags.writeable


def test_end_to_end_astronaut_flip(astronaut):
    pytest.importorskip("flip_evaluator")
    pvg, inter = vectorize(astronaut, return_intermediates=True)
    assert _flip(inter.image, _solve(pvg, "base+top")) <= MAX_BASE_TOP_FLIP


def _tiny_edge_model(path, side=64):
    """An ONNX net with DexiNed's I/O: 1×3×side² BGR in, seven 1×1×side² logit maps out."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    weight = numpy_helper.from_array(np.full((1, 3, 1, 1), 0.01, np.float32), "w")
    nodes = [helper.make_node("Conv", ["x", "w"], ["y"])]
    outputs = []
    for i in range(7):
        nodes.append(helper.make_node("Identity", ["y"], [f"o{i}"]))
        outputs.append(helper.make_tensor_value_info(f"o{i}", TensorProto.FLOAT, [1, 1, side, side]))
    graph = helper.make_graph(nodes, "tiny_edges",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, side, side])],
                              outputs, initializer=[weight])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def test_edge_model_path(tmp_path, astronaut):
    pytest.importorskip("onnx")
    model = _tiny_edge_model(tmp_path / "edges.onnx")
    small = cv2.resize(astronaut, (128, 128), interpolation=cv2.INTER_AREA)
    pvg = vectorize(small, edge_model=str(model))
    assert pvg.metadata["vectorizer"]["edge_model"] is True
    with pytest.raises(InputError, match="does not exist"):
        vectorize(small, edge_model=str(tmp_path / "missing.onnx"))


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    from pvgcl.cli import main
    code = main(["vectorize", str(tmp_path / "missing.png"), "-o", str(tmp_path / "out.pvg")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and err[0].startswith("pvgcl: error:")
    assert not (tmp_path / "out.pvg").exists()
    code = main(["vectorize", str(tmp_path / "missing.png"), "-o", str(tmp_path / "out.png")])
    assert code != 0 and ".pvg" in capsys.readouterr().err


def test_cli_vectorize_with_previews(tmp_path, astronaut, capsys):
    pytest.importorskip("pvgcl.renderer")
    from pvgcl import load
    from pvgcl.cli import main
    from pvgcl.io.images import write_image
    src = tmp_path / "in.png"
    write_image(src, cv2.resize(astronaut, (96, 96), interpolation=cv2.INTER_AREA))
    out = tmp_path / "out.pvg"
    code = main(["vectorize", str(src), "-o", str(out), "--preview", str(tmp_path / "prev"),
                 "--timings"])
    assert code == 0
    text = capsys.readouterr().out
    assert "curves" in text and "fields" in text
    pvg = load(out)
    assert pvg.counts()["rpr"] == 1
    for stem in ("original", "dc", "dc_hpr", "dc_spr", "base_middle", "base_top", "dc_rpr",
                 "primitives", "contact_sheet"):
        assert (tmp_path / "prev" / f"{stem}.png").is_file()


@pytest.mark.parametrize("image", [np.full((40, 56, 3), 0.5, np.float32),
                                   np.zeros((16, 16, 3), np.float32)])
def test_featureless_image_gets_an_anchor_curve_and_still_reconstructs(image):
    pvg = vectorize(image)
    assert len(pvg.curves) >= 1  # without Dirichlet pixels u would float by a constant
    assert np.abs(_solve(pvg, "base+top") - image).max() <= EXACT
