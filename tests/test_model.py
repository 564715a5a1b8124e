import numpy as np
import pytest

import pvgcl
from pvgcl import HierarchicalPVG, InputError


def make():
    pvg = HierarchicalPVG(width=40, height=30)
    curve = pvg.add_curve([(2, 2), (30, 20), (35, 5)], left=(1, 0, 0), right=[(0, 0, 1), (0, 1, 0), (1, 1, 1)],
                          label="skin")
    region = pvg.add_region([(5, 5), (15, 5), (15, 15), (5, 15)], laplacian=(20, 20, 20), kind="highlight")
    return pvg, curve, region


def test_colours_broadcast_per_vertex_and_readonly():
    pvg, curve, _ = make()
    assert curve.left.shape == (3, 3) and np.all(curve.left == [1, 0, 0])
    assert np.all(curve.right[1] == [0, 1, 0])
    with pytest.raises(ValueError):
        curve.points[0, 0] = 5.0  # edits must go through methods so renderers see them


def test_every_edit_bumps_its_level_only():
    pvg, curve, region = make()
    start = {lvl: pvg.version(lvl) for lvl in ("base", "middle", "top")}
    curve.set_colors(left=(0.5, 0.5, 0.5))
    curve.translate(1, 0)
    assert pvg.version("base") == start["base"] + 2
    assert pvg.version("middle") == start["middle"]
    region.opacity = 0.4
    region.set_laplacian((-3, -3, -3))
    region.translate(2, 2)
    assert pvg.version("middle") == start["middle"] + 3
    field = pvg.set_field("fine", np.zeros((30, 40, 3)))
    field.coefficient = 0.5
    field.enabled = False
    assert pvg.version("top") == start["top"] + 3
    assert pvg.version("base") == start["base"] + 2
    pvg.remove_region(region)
    assert pvg.regions == () and region._owner is None


def test_default_blend_follows_kind_and_delta_is_five_percent_of_diagonal():
    pvg, _, region = make()
    assert region.blend == "dodge"
    shadow = pvg.add_region([(0, 0), (30, 0), (30, 40)], laplacian=-5, kind="shadow")
    assert shadow.blend == "burn" and np.all(shadow.laplacian == -5)
    assert shadow.delta == pytest.approx(0.05 * 50.0)
    assert region.delta == pytest.approx(max(1.0, 0.05 * np.hypot(10, 10)))


@pytest.mark.parametrize("call, message", [
    (lambda p: p.add_curve([(0, 0)], left=(0, 0, 0), right=(1, 1, 1)), "a curve needs at least 2 points, got 1"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=(0, 0, 2), right=(1, 1, 1)),
     "left colours must be float RGB in [0, 1], got values in [0, 2]"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=[(0, 0, 0)] * 3, right=(1, 1, 1)),
     "left colours must be one RGB colour or one per vertex (2×3), got shape (3, 3)"),
    (lambda p: p.add_curve([(0, np.nan), (1, 1)], left=(0, 0, 0), right=(1, 1, 1)),
     "points contain NaN or infinite coordinates"),
    # a NaN or inf is reported as such wherever it is, before the range or the shape
    (lambda p: p.add_curve([(0, np.inf), (1e30, 1)], left=(0, 0, 0), right=(1, 1, 1)),
     "points contain NaN or infinite coordinates"),
    (lambda p: p.add_curve([(0, 0), (1e30, 1)], left=(0, 0, 0), right=(1, 1, 1)),
     "points must lie within ±1.04858e+06, got 1e+30"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=(0, 0, 0), right=(np.nan, 2, 1)),
     "right colours contain NaN or infinite values"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=[(0, 0, np.inf)] * 2, right=(1, 1, 1)),
     "left colours contain NaN or infinite values"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=[(0, 0, np.nan)] * 3, right=(1, 1, 1)),
     "left colours contain NaN or infinite values"),
    (lambda p: p.add_curve([(0, 0), (1, 1)], left=(0, -0.5, 0), right=(1, 1, 1)),
     "left colours must be float RGB in [0, 1], got values in [-0.5, 0]"),
    (lambda p: p.add_region([(0, 0), (1, 1), (2, 0)], laplacian=(1, 1, 1), kind="glow"),
     "kind must be one of 'highlight', 'shadow', got 'glow'"),
    (lambda p: p.add_region([(0, 0), (1, 1), (2, 0)], laplacian=(1, 1, 1), blend="screen"),
     "blend must be one of 'alpha', 'dodge', 'burn', got 'screen'"),
    (lambda p: p.add_region([(0, 0), (1, 1), (2, 0)], laplacian=(1, 1, 1), opacity=1.5),
     "opacity must be in [0, 1], got 1.5"),
    (lambda p: p.set_field("detail", np.zeros((30, 40, 3))),
     "field name must be one of 'fine', 'residual', got 'detail'"),
    (lambda p: p.set_field("fine", np.zeros((30, 41, 3))), "field 'fine' has shape (30, 41), the PVG is 30×40"),
])
def test_bad_primitives_are_rejected_with_clear_messages(call, message):
    pvg, _, _ = make()
    with pytest.raises(InputError) as info:
        call(pvg)
    assert str(info.value) == message


def test_size_limits():
    with pytest.raises(InputError, match="exceeds the limit"):
        HierarchicalPVG(100000, 10)
    with pytest.raises(InputError, match="must be positive"):
        HierarchicalPVG(0, 10)
    with pytest.raises(InputError, match="must be integers"):
        HierarchicalPVG(10.5, 10)


def test_set_points_takes_any_count_and_resamples_the_colours():
    pvg = HierarchicalPVG(64, 64)
    curve = pvg.add_curve([(4, 10), (30, 10), (60, 40)], left=[(0, 0, 0), (0.5, 0.5, 0.5), (1, 1, 1)],
                          right=(0.2, 0.4, 0.6))
    before = pvgcl.rasterize(pvg, "base")
    # the same polyline with a vertex in the middle of every segment
    pts = curve.points
    dense = np.insert(pts, [1, 2], [(pts[0] + pts[1]) / 2, (pts[1] + pts[2]) / 2], axis=0)
    version = pvg.version("base")
    curve.set_points(dense)
    assert pvg.version("base") > version and len(curve.points) == 5
    # arc-length fractions: the midpoint of the first segment (26 of 68.4 px) gets the lerp
    assert np.allclose(curve.left[1], 0.25)
    after = pvgcl.rasterize(pvg, "base")
    # (the sides are sampled from each vertex on: a few chain pixels shift)
    both = after.mask & before.mask
    assert (after.mask ^ before.mask).sum() <= 0.15 * both.sum()
    assert np.abs(after.values - before.values)[both].max() < 0.03
    assert np.allclose(curve.right, (0.2, 0.4, 0.6))
    curve.set_points([(0, 0), (10, 10)], left=(1, 0, 0))
    assert curve.left.shape == (2, 3) and np.allclose(curve.left, (1, 0, 0))
    with pytest.raises(InputError, match="a curve needs at least 2 points, got 1"):
        curve.set_points([(0, 0)])
    with pytest.raises(InputError, match=r"left colours must be one RGB colour or one per vertex \(2×3\)"):
        curve.set_points([(0, 0), (1, 1)], left=[(1, 0, 0)] * 3)


def test_curves_by_label_matches_labels_and_sides():
    pvg = HierarchicalPVG(32, 32)
    lip = pvg.add_curve([(1, 1), (5, 5)], (0, 0, 0), (1, 1, 1), label="lip")
    edge = pvg.add_curve([(1, 5), (5, 9)], (0, 0, 0), (1, 1, 1), label="skin",
                         side_labels=("lip", "skin"))
    pvg.add_curve([(9, 1), (15, 5)], (0, 0, 0), (1, 1, 1), label="eye")
    assert pvg.curves_by_label("lip") == (lip, edge)
    assert pvg.curves_by_label("lip", sides=False) == (lip,)
    assert len(pvg.curves_by_label("lip", "eye")) == 3
    assert pvg.curves_by_label("brow") == ()


def test_primitive_cannot_join_two_pvgs():
    a, curve, _ = make()
    b = HierarchicalPVG(10, 10)
    with pytest.raises(InputError, match="already belongs to another PVG"):
        b._adopt(curve, b._curves)
    assert issubclass(pvgcl.PVGFormatError, ValueError)


def test_side_labels_fall_back_to_the_label():
    pvg, curve, _ = make()
    assert curve.side_labels == ("skin", "skin")
    before = pvg.version("base")
    curve.side_labels = ("hair", None)
    assert curve.side_labels == ("hair", "skin") and pvg.version("base") == before + 1
    with pytest.raises(InputError, match="side_labels must be a pair"):
        curve.side_labels = "hair"


@pytest.mark.parametrize("value, fill, message", [
    (1e6, 0.0, None),                      # at the limit
    (1e6 + 1, 0.0, "a field laplacian must lie within ±1e+06, got 1e+06"),
    (-2e6, 0.0, "a field laplacian must lie within ±1e+06, got 2e+06"),
    (np.nan, 0.0, "a field laplacian contains NaN or infinite values"),
    (-np.inf, 0.9, "a field laplacian contains NaN or infinite values"),
    (np.nan, 1e30, "a field laplacian contains NaN or infinite values"),
    (0.5, 0.9, None),                      # magnitudes summing to far more than the limit
    (0.5, 3e5, None),
    (0.5, 2e6, "a field laplacian must lie within ±1e+06, got 2e+06"),
])
def test_field_values_are_checked_against_the_limit_and_finiteness(value, fill, message):
    laplacian = np.full((480, 640, 3), fill, np.float32)
    laplacian[300, 17, 1] = value
    pvg = HierarchicalPVG(640, 480)
    if message is None:
        assert np.array_equal(pvg.set_field("fine", laplacian).laplacian, laplacian)
    else:
        with pytest.raises(InputError) as info:
            pvg.set_field("fine", laplacian)
        assert str(info.value) == message
    with pytest.raises(InputError, match="boundary contains NaN"):
        pvg.set_field("fine", np.zeros((480, 640, 3)), boundary=np.full((480, 640, 3), np.nan))
