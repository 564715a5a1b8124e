"""Diffusion curves: tracing, simplification, side colours, labels, parsing."""
import math
from pathlib import Path

import numpy as np
import pytest

from pvgcl.errors import InputError
from pvgcl.model import HierarchicalPVG
from pvgcl.rasterize import rasterize_base
from pvgcl.vectorization import curves, edges, parsing

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
INSIDE = np.array([0.85, 0.35, 0.25])
OUTSIDE = np.array([0.20, 0.45, 0.75])


def _disc(h=96, w=96, cx=47.3, cy=49.1, r=25.0):
    yy, xx = np.mgrid[0:h, 0:w]
    inside = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
    img = np.where(inside[..., None], INSIDE, OUTSIDE).astype(np.float32)
    return img, inside, (cx, cy, r)


def _left_normals(points):
    d = np.gradient(points, axis=0)
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_disc_gives_a_closed_curve_with_the_right_side_colours(ctx):
    img, _, (cx, cy, r) = _disc()
    em = edges.probability_edges(img, ctx)
    specs = curves.extract_curves(img, em, None, None)
    assert len(specs) >= 1
    spec = max(specs, key=lambda s: s.length)
    assert spec.closed and spec.length > 0.9 * 2 * math.pi * r
    radius = np.hypot(spec.points[:, 0] - cx, spec.points[:, 1] - cy)
    assert np.all(np.abs(radius - r) < 1.0)
    # which side faces the centre, by the model's left-normal convention
    n = _left_normals(spec.points[:-1])
    to_centre = np.array([cx, cy]) - spec.points[:-1]
    left_inside = np.sum(n * to_centre, axis=1) > 0
    assert left_inside.all() or (~left_inside).all()
    inner, outer = (spec.left, spec.right) if left_inside[0] else (spec.right, spec.left)
    assert np.abs(inner - INSIDE).max() < 0.02
    assert np.abs(outer - OUTSIDE).max() < 0.02
    # and the rasterized sides carry those colours
    pvg = HierarchicalPVG(96, 96)
    curves.add_curves(pvg, [spec])
    mask, values = rasterize_base(pvg)
    yy, xx = np.nonzero(mask)
    d = np.hypot(xx - cx, yy - cy)
    assert np.abs(values[mask][d < r - 0.3] - INSIDE).max() < 0.03
    assert np.abs(values[mask][d > r + 0.3] - OUTSIDE).max() < 0.03
    assert mask.sum() < 2.6 * spec.length


def test_side_colors_pick_the_flat_side_of_a_blurred_edge():
    x = np.arange(64, dtype=np.float32)
    ramp = 1 / (1 + np.exp(-(x - 31.5) / 1.0))
    img = (OUTSIDE + (INSIDE - OUTSIDE) * ramp[None, :, None]).repeat(40, 0).astype(np.float32)
    line = np.stack([np.full(30, 31.5), np.arange(5, 35, dtype=float)], axis=1)   # walking down
    left, right = curves.side_colors(img, line, reach=6.0)
    # walking down (+y), the left normal (dy, −dx) = (+1, 0) points to +x: INSIDE
    assert np.abs(left - INSIDE).max() < 0.02
    assert np.abs(right - OUTSIDE).max() < 0.02


def test_side_colors_filter_outliers_along_the_curve():
    img = np.zeros((40, 60, 3), np.float32)
    img[:, :30] = OUTSIDE
    img[:, 30:] = INSIDE
    img[20, 32:36] = (1.0, 1.0, 1.0)          # a one-pixel "hair" crossing the edge
    line = np.stack([np.full(30, 29.5), np.arange(5, 35, dtype=float)], axis=1)
    left, right = curves.side_colors(img, line)
    assert np.abs(left - INSIDE).max() < 0.02


def test_step_edge_traces_to_a_straight_polyline(ctx):
    img = np.zeros((60, 90, 3), np.float32)
    img[:, :45] = (0.9, 0.8, 0.3)
    img[:, 45:] = (0.2, 0.3, 0.6)
    em = edges.probability_edges(img, ctx)
    lines = curves.trace_curves(em.thin)
    assert len(lines) == 1
    line = lines[0]
    assert len(line) <= 4                       # simplified to (almost) one segment
    assert np.all(np.abs(line[:, 0] - 44.5) <= 0.5)
    assert np.ptp(line[:, 1]) > 50


def test_tracing_junctions_loops_and_short_fragments():
    m = np.zeros((80, 80), bool)
    m[40, 5:75] = True                          # a T: horizontal bar ...
    m[41:75, 40] = True                         # ... and its stem
    m[5:8, 5] = True                            # a 3-pixel fragment
    yy, xx = np.mgrid[0:80, 0:80]
    ring = np.abs(np.hypot(xx - 60, yy - 18) - 10) < 0.5
    m |= ring
    chains = curves.trace_chains(m)
    lines = curves.trace_curves(m, min_length=8)
    closed = [c for c in lines if np.all(c[0] == c[-1])]
    assert len(closed) == 1
    open_ = [c for c in lines if not np.all(c[0] == c[-1])]
    assert len(open_) == 3                      # the T's three arms; the fragment is gone
    ends = np.vstack([np.vstack([c[0], c[-1]]) for c in open_])
    # all three arms reach one junction pixel next to (40, 40)
    near = ends[np.hypot(ends[:, 0] - 40, ends[:, 1] - 40) < 1.5]
    assert len(near) == 3 and np.all(near == near[0])
    assert any(len(rc) == 3 for rc, _ in chains)


def test_skeleton_keeps_topology_of_thick_strokes():
    import cv2

    yy, xx = np.mgrid[0:100, 0:100]
    thick = (np.abs(np.hypot(xx - 50, yy - 50) - 22) < 3) | ((np.abs(yy - 50) < 2) & (xx < 20))
    sk = curves.skeleton(thick)
    assert sk.sum() < thick.sum() / 3
    n_thick = cv2.connectedComponents(thick.astype(np.uint8), connectivity=8)[0]
    n_sk = cv2.connectedComponents(sk.astype(np.uint8), connectivity=8)[0]
    assert n_sk == n_thick
    block = sk[:-1, :-1] & sk[1:, :-1] & sk[:-1, 1:] & sk[1:, 1:]
    assert not block.any()


def test_simplify_respects_both_tolerances():
    t = np.linspace(0, 6, 600)
    pts = np.stack([t * 20, 10 * np.sin(t)], axis=1)
    col = np.stack([t / 6, 1 - t / 6, 0.5 + 0.3 * np.sin(3 * t)], axis=1)
    keep = curves.simplify(pts, col, tolerance=0.5, color_tolerance=0.02)
    assert keep[0] == 0 and keep[-1] == len(pts) - 1 and len(keep) < 120
    arc = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    for a, b in zip(keep[:-1], keep[1:]):
        chord = pts[b] - pts[a]
        rel = pts[a:b + 1] - pts[a]
        dist = np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / np.hypot(*chord)
        s = (arc[a:b + 1] - arc[a]) / (arc[b] - arc[a])
        interp = col[a] + (col[b] - col[a]) * s[:, None]
        assert dist.max() <= 0.5 + 1e-9
        assert np.abs(col[a:b + 1] - interp).max() <= 0.02 + 1e-9
    geometry_only = curves.simplify(pts, tolerance=0.5)
    assert len(geometry_only) <= len(keep)


def test_mask_membership_splits_curves(ctx):
    img, _, (cx, cy, r) = _disc()
    em = edges.probability_edges(img, ctx)
    mask = np.zeros((96, 96), np.float32)
    mask[:, :int(cx)] = 1.0                      # I_m covers the left half only
    specs = curves.extract_curves(img, em, mask, None)
    inside = [s for s in specs if s.in_mask]
    outside = [s for s in specs if not s.in_mask]
    assert inside and outside
    assert all(s.points[:, 0].mean() < cx for s in inside)
    assert all(s.points[:, 0].mean() > cx for s in outside)
    total = sum(s.length for s in specs)
    assert total > 0.9 * 2 * math.pi * r


def test_labels_from_a_parsing_map(ctx):
    img, inside, _ = _disc()
    em = edges.probability_edges(img, ctx)
    lab = np.where(inside, 4, 1).astype(np.uint8)         # an eye on skin
    specs = curves.extract_curves(img, em, None, lab)
    assert {s.label for s in specs} == {"eye"}
    lab = np.where(inside, 13, 0).astype(np.uint8)        # hair on background
    specs = curves.extract_curves(img, em, None, lab)
    assert {s.label for s in specs} == {"hair"}
    # each side names its own part: hair inside the disc, background outside
    spec = max(specs, key=lambda s: s.length)
    n = _left_normals(spec.points[:-1])
    left_inside = np.sum(n * (np.array([47.3, 49.1]) - spec.points[:-1]), axis=1) > 0
    expect = ("hair", "background") if left_inside.mean() > 0.5 else ("background", "hair")
    assert spec.side_labels == expect
    pvg = HierarchicalPVG(96, 96)
    assert curves.add_curves(pvg, [spec])[0].side_labels == expect
    assert parsing.curve_label((1, 11)) == "lip"
    assert parsing.curve_label((0, 1)) == "skin"
    assert parsing.CURVE_LABEL_OF[5] == "eye" and parsing.LABELS[17] == "neck"


def test_length_budget_drops_the_weakest(ctx):
    img, _, _ = _disc()
    img[8:16, 5:90] = img[8:16, 5:90] * 0.8 + 0.2       # a fainter band
    em = edges.probability_edges(img, ctx, low=0.01, high=0.02)
    all_specs = curves.extract_curves(img, em, None, None, length_budget=1.0)
    assert sum(s.length for s in all_specs) > 300
    tight = curves.extract_curves(img, em, None, None, length_budget=200 / 96 ** 2)
    assert sum(s.length for s in tight) <= 200
    assert len(tight) < len(all_specs)
    assert max(s.strength for s in tight) == max(s.strength for s in all_specs)


def test_extract_curves_checks_shapes(ctx):
    img, _, _ = _disc()
    em = edges.probability_edges(img, ctx)
    with pytest.raises(InputError):
        curves.extract_curves(img[:50], em, None, None)
    with pytest.raises(InputError):
        curves.extract_curves(img, em, np.zeros((10, 10)), None)


def test_real_portrait_budget_and_labels(ctx):
    if not (DATA / "portraits").is_dir():
        pytest.skip(f"shared data folder {DATA} is absent (only in the development workspace)")
    from pvgcl.io.images import read_image, read_label_map
    from pvgcl.illumination import highlights, shadows
    from pvgcl.vectorization import dcmask

    img = read_image(DATA / "portraits" / "celebahq_test_1.jpg")
    lab = read_label_map(DATA / "parsing" / "celebahq_test_1_pred.png", img.shape)
    em = edges.probability_edges(img, ctx)
    m = dcmask.dc_mask(img, highlights(img), shadows(img), parsing=lab, ctx=ctx)
    specs = curves.extract_curves(img, em, m, lab)
    pvg = HierarchicalPVG(img.shape[1], img.shape[0])
    curves.add_curves(pvg, specs)
    mask, _ = rasterize_base(pvg)
    assert mask.mean() <= 0.05
    names = {s.label for s in specs}
    assert {"eye", "hair", "lip"} <= names
    assert any(s.in_mask for s in specs) and not all(s.in_mask for s in specs)


def _all_inside(spec, box):
    x0, y0, x1, y1 = box
    p = spec.points
    return bool(np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)))


def test_astronaut_base_level_carries_the_facial_features(ctx):
    """The face is ~110 px of a 512² photo: its eyes, nose and mouth still get curves."""
    from skimage import data

    from pvgcl.vectorization import Vectorizer

    pvg, inter = Vectorizer(ctx).run(data.astronaut(), return_intermediates=True)
    assert inter.dirichlet.mean() <= 0.05
    face = (185, 90, 265, 170)            # inside her face, off its contour
    eyes = (185, 90, 265, 125)
    mouth = (185, 130, 265, 168)
    assert sum(_all_inside(s, face) for s in inter.curve_specs) >= 8
    assert sum(_all_inside(s, eyes) for s in inter.curve_specs) >= 2
    assert sum(_all_inside(s, mouth) for s in inter.curve_specs) >= 3
    # every curve with a facial-feature label or inside the face is in the PVG
    assert sum(1 for c in pvg.curves if c.label in ("eye", "brow", "lip", "nose", "mouth")
               or _all_inside(c, face)) >= 8


def test_face_saliency_scales_with_the_face():
    small = np.zeros((512, 512), np.uint8)
    small[90:190, 180:270] = 1                 # a 90×100 face
    small[120:130, 200:215] = 4                # an eye: part of the face, not a hole
    big = np.zeros((512, 512), np.uint8)
    big[60:460, 80:430] = 1
    fs, fb = curves.face_saliency(small), curves.face_saliency(big)
    assert fs.box == (180, 90, 270, 190)
    assert fs.min_length < fb.min_length <= curves.default_min_length((512, 512))
    assert fs.min_length >= curves.FACE_MIN_LENGTH_PX
    assert fs.weight[125, 207] == curves.FACE_INTERIOR_BOOST
    assert fs.weight[140, 275] == curves.FACE_NEAR_BOOST and fs.weight[10, 10] == 1.0
    assert curves.face_saliency(np.zeros((64, 64), np.uint8)) is None


def test_chain_lengths_agree_with_chain_length():
    rng = np.random.default_rng(3)
    mask = rng.random((60, 80)) > 0.8
    chains = curves.trace_chains(mask)
    assert len(chains) > 5
    from pvgcl.vectorization.curves.tracing import chain_lengths
    expected = [curves.chain_length(c.pixels[:, ::-1], c.closed) for c in chains]
    np.testing.assert_allclose(chain_lengths(chains), expected, rtol=1e-12, atol=1e-12)
    # a loop's closing step counts, a single pixel has no length
    square = curves.Chain(np.array([[0, 0], [0, 1], [1, 1], [1, 0]]), True)
    dot = curves.Chain(np.array([[5, 5]]), True)
    np.testing.assert_allclose(chain_lengths([square, dot]), [4.0, 0.0])


def test_median_of_nine_network_is_the_median():
    """By the 0-1 principle a comparator network selects the median of every
    input iff it does of every binary one: all 512 of them, then random
    reals against numpy's median."""
    from pvgcl.vectorization.curves.sides import _window_median
    binary = ((np.arange(512)[:, None] >> np.arange(9)) & 1).T.astype(np.float64)[:, :, None]
    np.testing.assert_array_equal(_window_median(binary), np.median(binary, axis=0))
    values = np.random.default_rng(3).random((9, 500, 6))
    np.testing.assert_array_equal(_window_median(values), np.median(values, axis=0))
    np.testing.assert_array_equal(_window_median(values[:5]), np.median(values[:5], axis=0))
