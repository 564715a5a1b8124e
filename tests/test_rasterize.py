import numpy as np
import pytest
from scipy import ndimage

from pvgcl import HierarchicalPVG, InputError, parse_levels, rasterize
from pvgcl.rasterize import (SAMPLE_STEP, SIDE_OFFSET, side_normals, rasterize_base, region_pattern,
                             scaled_shape, to_render_coords, top_laplacian)

LEFT, RIGHT = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
FOUR = ndimage.generate_binary_structure(2, 1)


def side_leaks(mask, values):
    """Free 4-connected regions that touch both side colours.

    The one-pixel channels left between the two sides of a curve touch both by
    design (they blend the two colours); a leak is a component that also
    reaches further than 2 px from every Dirichlet pixel.
    """
    left = mask & (values[..., 0] > 0.5)
    right = mask & (values[..., 2] > 0.5)
    labels, n = ndimage.label(~mask, structure=FOUR)
    depth = ndimage.distance_transform_edt(~mask)
    leaks = 0
    for i in range(1, n + 1):
        component = labels == i
        grown = ndimage.binary_dilation(component, structure=FOUR)
        if (grown & left).any() and (grown & right).any() and depth[component].max() > 2:
            leaks += 1
    return leaks


@pytest.mark.parametrize("angle", np.linspace(0, np.pi, 13))
def test_two_sided_straight_curves_never_leak(angle):
    pvg = HierarchicalPVG(64, 64)
    d = np.array([np.cos(angle), np.sin(angle)])
    pvg.add_curve([32 - 60 * d, 32 + 60 * d], left=LEFT, right=RIGHT)
    c = rasterize(pvg)
    assert side_leaks(c.mask, c.values) == 0
    # every free pixel lies in a component touching exactly one side colour, and
    # that side is the geometric one: left = normal (dy, -dx)
    normal = np.array([d[1], -d[0]])
    yy, xx = np.mgrid[0:64, 0:64]
    dist = (xx - 32) * normal[0] + (yy - 32) * normal[1]
    left_px = c.mask & (c.values[..., 0] > 0.5)
    assert np.all(dist[left_px] > 0)
    assert np.all(dist[c.mask & (c.values[..., 2] > 0.5)] < 0)


def test_closed_wiggly_curve_separates_inside_from_outside():
    pvg = HierarchicalPVG(96, 96)
    t = np.linspace(0, 2 * np.pi, 90)
    r = 30 + 6 * np.sin(5 * t)
    pts = np.c_[48 + r * np.cos(t), 48 + r * np.sin(t)]
    pts[-1] = pts[0]
    curve = pvg.add_curve(pts, left=LEFT, right=RIGHT)
    assert curve.closed
    c = rasterize(pvg)
    assert side_leaks(c.mask, c.values) == 0
    labels, _ = ndimage.label(~c.mask, structure=FOUR)
    inside = ndimage.binary_dilation(labels == labels[48, 48], structure=FOUR) & c.mask
    # t runs clockwise on screen (y down), so the left side is outside
    assert np.all(c.values[inside][:, 2] == 1.0)


def test_colours_interpolate_along_the_curve():
    pvg = HierarchicalPVG(50, 10)
    pvg.add_curve([(5, 5), (45, 5)], left=[(0, 0, 0), (1, 1, 1)], right=(0.5, 0.5, 0.5))
    mask, values = rasterize_base(pvg)
    row = 4  # left side of a rightward curve is up (smaller y)
    cols = np.nonzero(mask[row])[0]
    assert np.all(np.diff(values[row, cols, 0]) >= -1e-7)
    assert values[row, 25, 0] == pytest.approx(0.5 + (25 - 25) / 40, abs=0.05)


def test_region_pattern_integrates_to_p_inside_and_zero_overall():
    p = np.array([20.0, -4.0, 1.0])
    poly = np.array([(10, 10), (50, 12), (45, 40), (12, 38)], float)
    pat = region_pattern(poly, [], p, delta=3.0, shape=(64, 64))
    inner = pat.support & (pat.pattern[..., 0] < 0)
    # paper sign: P > 0 brightens, which is -P on the renderer's Δ inside Ω'
    assert np.allclose(pat.pattern[inner].sum(axis=0), -p, rtol=1e-5)
    assert np.allclose(pat.pattern.sum(axis=(0, 1)), 0, atol=1e-4)
    assert np.all(pat.pattern[~pat.support] == 0)


def test_region_holes_are_excluded():
    outer = [(5, 5), (55, 5), (55, 55), (5, 55)]
    hole = [(20, 20), (40, 20), (40, 40), (20, 40)]
    pat = region_pattern(np.array(outer, float), [np.array(hole, float)], (1, 1, 1), 2.0, (60, 60))
    assert not pat.support[30 - pat.y0, 30 - pat.x0]
    assert pat.support[10 - pat.y0, 10 - pat.x0]


def test_scale_keeps_the_integral_laplacian_and_scales_fields():
    pvg = HierarchicalPVG(40, 40)
    pvg.add_curve([(0, 0), (39, 0)], left=(0, 0, 0), right=(1, 1, 1))
    pvg.add_region([(10, 10), (30, 10), (30, 30), (10, 30)], laplacian=(6, 6, 6), kind="highlight",
                   profile="mesa")
    one, two = rasterize(pvg, "base+middle"), rasterize(pvg, "base+middle", scale=2.0)
    assert two.mask.shape == (80, 80)
    neg1 = one.laplacian[..., 0][one.laplacian[..., 0] < 0].sum()
    neg2 = two.laplacian[..., 0][two.laplacian[..., 0] < 0].sum()
    assert neg1 == pytest.approx(-6, rel=1e-5) and neg2 == pytest.approx(-6, rel=1e-5)
    field = np.full((40, 40, 3), 0.01, np.float32)
    pvg.set_field("residual", field)
    f2 = top_laplacian(pvg, parse_levels("top"), scale=2.0)
    assert f2.shape == (80, 80, 3) and np.allclose(f2, 0.0025, rtol=1e-4)


def residual_pvg():
    rng = np.random.default_rng(1)
    pvg = HierarchicalPVG(48, 48)
    pvg.add_curve([(0, 24), (47, 24)], left=(0.2, 0.2, 0.2), right=(0.8, 0.8, 0.8))
    residual = rng.normal(0, 0.01, (48, 48, 3)).astype(np.float32)
    pvg.set_field("residual", residual)
    poly = [(5, 5), (20, 5), (20, 20), (5, 20)]
    region = pvg.add_region(poly, laplacian=(8, 8, 8), kind="highlight", profile="mesa",
                            origin={"polygon": poly, "laplacian": (8, 8, 8)})
    return pvg, region, residual


def test_unedited_extracted_regions_are_compensated_by_the_residual():
    pvg, region, residual = residual_pvg()
    c = rasterize(pvg)
    assert np.allclose(c.laplacian[~c.mask], residual[~c.mask], atol=1e-6)
    region.set_laplacian((16, 16, 16))  # doubling the highlight adds it once more
    edited = rasterize(pvg).laplacian
    alone = rasterize(pvg, "base+middle").laplacian
    assert np.allclose(edited - residual * ~c.mask[..., None], alone / 2, atol=1e-5)


def test_alpha_blend_replaces_what_lies_beneath():
    pvg, region, residual = residual_pvg()
    region.blend = "alpha"
    region.opacity = 0.25
    pvg.remove_region(region)
    poly = [(5, 5), (20, 5), (20, 20), (5, 20)]
    r = pvg.add_region(poly, laplacian=(8, 8, 8), kind="highlight", blend="alpha", opacity=0.25,
                       profile="mesa")
    pat = region_pattern(r.polygon, [], r.laplacian, r.delta, (48, 48))
    f = rasterize(pvg).laplacian
    win = f[pat.window]
    expect = 0.75 * residual[pat.window] + 0.25 * pat.pattern
    s = pat.support
    assert np.allclose(win[s], expect[s], atol=1e-6)


def test_levels_select_what_is_rendered():
    pvg, region, residual = residual_pvg()
    assert not rasterize(pvg, "base").laplacian.any()
    assert np.allclose(rasterize(pvg, "dc,rpr").laplacian[~rasterize(pvg).mask], residual[~rasterize(pvg).mask])
    pvg.fields["residual"].enabled = False
    assert not rasterize(pvg, "top").laplacian.any()
    assert parse_levels("base+middle") == {"dc", "hpr", "spr"}
    assert parse_levels(["top"]) == {"dc", "fpr", "rpr"}
    with pytest.raises(InputError, match="unknown level 'skin'"):
        parse_levels("base+skin")
    with pytest.raises(InputError, match="scale must be a positive number"):
        rasterize(pvg, scale=0)


def test_field_boundaries_offset_the_curve_values_when_rendered():
    pvg = HierarchicalPVG(32, 32)
    pvg.add_curve([(0, 16), (31, 16)], left=(0.2, 0.2, 0.2), right=(0.6, 0.6, 0.6))
    offsets = np.full((32, 32, 3), 0.1, np.float32)
    pvg.set_field("residual", np.zeros((32, 32, 3)), boundary=offsets)
    pvg.set_field("fine", np.zeros((32, 32, 3)), boundary=offsets * 0.5, coefficient=2.0)
    base = rasterize(pvg, "base")
    top = rasterize(pvg)
    m = base.mask
    assert np.allclose(top.values[m], base.values[m] + 0.1 + 2.0 * 0.05)
    assert np.allclose(rasterize(pvg, "dc,rpr").values[m], base.values[m] + 0.1)
    assert not top.values[~m].any()
    pvg.fields["fine"].enabled = False
    assert np.allclose(rasterize(pvg, scale=2.0).values[rasterize(pvg, scale=2.0).mask],
                       rasterize(pvg, "base", scale=2.0).values[rasterize(pvg, "base", scale=2.0).mask] + 0.1)


def _curve_side_samples(curve, scale: float):
    """Reference: both sides of one curve sampled on their own (render coords)."""
    pts = to_render_coords(curve.points, scale)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
    pts, left, right = pts[keep], curve.left[keep], curve.right[keep]
    if len(pts) < 2:
        return []
    closed = curve.closed and len(pts) > 2 and np.allclose(pts[0], pts[-1])
    if closed:
        pts, left, right = pts[:-1], left[:-1], right[:-1]
        pts = np.vstack([pts, pts[:1]])
        left = np.vstack([left, left[:1]])
        right = np.vstack([right, right[:1]])
        normals = side_normals(pts[:-1], closed=True)
        normals = np.vstack([normals, normals[:1]])
    else:
        normals = side_normals(pts, closed=False)
    out = []
    for sign, colors in ((1.0, left), (-1.0, right)):
        side = pts + sign * SIDE_OFFSET * normals
        out.append(_sample_polyline(side, colors))
    return out


def _sample_polyline(pts: np.ndarray, colors: np.ndarray):
    """Points every ≤ SAMPLE_STEP px along a polyline, with interpolated colours."""
    a, b = pts[:-1], pts[1:]
    seg_len = np.hypot(*(b - a).T)
    n = np.maximum(np.ceil(seg_len / SAMPLE_STEP).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(a)), n)
    start = np.cumsum(n) - n
    t = (np.arange(n.sum()) - np.repeat(start, n)) / np.repeat(n, n)
    t = t[:, None]
    xy = a[seg] * (1 - t) + b[seg] * t
    rgb = colors[:-1][seg] * (1 - t) + colors[1:][seg] * t
    # the final vertex closes the chain
    xy = np.vstack([xy, pts[-1:]])
    rgb = np.vstack([rgb, colors[-1:]])
    return xy, rgb


def _per_curve_base(pvg, scale):
    """rasterize_base as one loop per curve (the batched version must match it bit for bit)."""
    h, w = scaled_shape(pvg, scale)
    samples = [s for c in pvg.curves for s in _curve_side_samples(c, scale)]
    values = np.zeros((h, w, 3), np.float32)
    if not samples:
        return np.zeros((h, w), bool), values
    xy = np.vstack([s[0] for s in samples])
    rgb = np.vstack([s[1] for s in samples])
    col, row = np.rint(xy[:, 0]).astype(np.int64), np.rint(xy[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    index, rgb = row[inside] * w + col[inside], rgb[inside]
    count = np.bincount(index, minlength=h * w)
    hit = count > 0
    flat = values.reshape(-1, 3)
    for ch in range(3):
        flat[hit, ch] = np.bincount(index, weights=rgb[:, ch], minlength=h * w)[hit] / count[hit]
    return hit.reshape(h, w), values


@pytest.mark.parametrize("scale", [1.0, 2.0, 0.5])
def test_batched_base_matches_the_per_curve_rasterization(scale):
    rng = np.random.default_rng(3)
    pvg = HierarchicalPVG(width=80, height=60)
    for _ in range(12):
        pts = rng.uniform(-5, 85, (int(rng.integers(2, 9)), 2))
        if rng.random() < 0.3:
            pts[1] = pts[0]                      # repeated vertex
        if rng.random() < 0.4 and len(pts) > 2:
            pts = np.vstack([pts, pts[:1]])      # closed
        pvg.add_curve(pts, left=rng.uniform(0, 1, (len(pts), 3)), right=rng.uniform(0, 1, 3))
    mask, values = rasterize_base(pvg, scale)
    ref_mask, ref_values = _per_curve_base(pvg, scale)
    assert np.array_equal(mask, ref_mask) and np.array_equal(values, ref_values)


def test_apply_middle_pattern_cache_matches_uncached_and_is_pruned():
    from pvgcl.rasterize import apply_middle
    from pvgcl.solver.synthetic import add_random_region, synthetic_pvg

    pvg = synthetic_pvg(160, 128, seed=2, n_regions=4)
    kinds = parse_levels(None)
    top = top_laplacian(pvg, kinds)
    cache = {}

    def check():
        cached = apply_middle(top.copy(), pvg, kinds, cache=cache)
        assert np.array_equal(cached, apply_middle(top.copy(), pvg, kinds))

    check()
    n = len(cache)
    assert n >= len(pvg.regions)
    check()                                     # all hits
    assert len(cache) == n
    region = add_random_region(pvg, np.random.default_rng(1))
    check()
    assert len(cache) == n + 1
    pvg.regions[0].scale_laplacian(1.5)        # P is part of the key
    pvg.regions[1].translate(3.0, -2.0)        # so is the geometry
    pvg.regions[2].opacity = 0.5               # opacity is not
    check()
    pvg.remove_region(region)
    check()                                     # the removed region's pattern is dropped
    assert len(cache) == n


def test_changed_box_between_middle_runs():
    """The box from two apply_middle logs bounds where their f differ; with
    nothing changed there is none."""
    from pvgcl.rasterize import apply_middle, changed_box_between
    from pvgcl.solver.synthetic import synthetic_pvg
    pvg = synthetic_pvg(200, 160, seed=3, n_regions=4)
    kinds = parse_levels(None)
    cache = {}
    top = np.zeros((160, 200, 3), np.float32)

    def run():
        log = []
        return apply_middle(top.copy(), pvg, kinds, cache=cache, log=log), log

    def assert_bounds(box, a, b):
        y0, y1, x0, x1 = box
        diff = np.argwhere(np.any(a != b, axis=2))
        assert len(diff)
        assert diff[:, 0].min() >= y0 and diff[:, 0].max() < y1
        assert diff[:, 1].min() >= x0 and diff[:, 1].max() < x1

    f0, log0 = run()
    assert changed_box_between(log0, run()[1]) is None
    pvg.regions[1].scale_laplacian(1.5)                    # additive steps only
    f1, log1 = run()
    box = changed_box_between(log0, log1)
    assert_bounds(box, f0, f1)
    # the steps that differ are the scaled region's (its pattern is new)
    changed = [e[0] for e in log1 if e[:2] not in [d[:2] for d in log0]]
    assert changed and box == (min(b[0] for b in changed), max(b[1] for b in changed),
                               min(b[2] for b in changed), max(b[3] for b in changed))
    pvg.regions[3].blend = "alpha"                          # an alpha blend after it
    f2, log2 = run()
    pvg.regions[1].scale_laplacian(1 / 1.5)
    f3, log3 = run()
    box = changed_box_between(log2, log3)
    assert_bounds(box, f2, f3)
    first = next(i for i, (a, b) in enumerate(zip(log2, log3)) if a[:2] != b[:2])
    later = [e[0] for e in log2[first:] + log3[first:]]
    assert box == (min(b[0] for b in later), max(b[1] for b in later),
                   min(b[2] for b in later), max(b[3] for b in later))


def test_rasterize_base_again_after_an_edit_sees_the_edit():
    # the last result is kept per PVG and base version: an edit must redo it
    pvg = HierarchicalPVG(40, 30)
    curve = pvg.add_curve([(5, 5), (35, 25)], left=(1, 0, 0), right=(0, 0, 1))
    mask, values = rasterize_base(pvg)
    assert not mask.flags.writeable and not values.flags.writeable
    red = values[mask][:, 0].max()
    curve.set_colors(left=(0, 1, 0))
    mask2, values2 = rasterize_base(pvg)
    assert np.array_equal(mask2, mask)
    assert values2[mask2][:, 0].max() < red       # the left side is green now
    other = HierarchicalPVG(40, 30)                # another PVG, same base version
    other.add_curve([(5, 25), (35, 5)], left=(1, 0, 0), right=(0, 0, 1))
    assert not np.array_equal(rasterize_base(other)[0], mask)
