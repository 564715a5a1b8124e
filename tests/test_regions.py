"""Middle-level regions (hPR / sPR): extraction, sign, limits, insertion."""
import cv2
import numpy as np
import pytest

from pvgcl import HierarchicalPVG, InputError, rasterize
from pvgcl.illumination import highlights, shadows
from pvgcl.solver.reference import reference_solve
from pvgcl.vectorization.regions import (MAX_REGIONS, add_regions, extract_regions,
                                         unit_response)

SIZE = 96
SKIN = np.array([0.78, 0.58, 0.48], np.float32)
CENTRE = (56, 40)  # (x, y) of the drawn blob


def _blob(sigma=9.0, centre=CENTRE):
    yy, xx = np.mgrid[:SIZE, :SIZE]
    return np.exp(-((xx - centre[0]) ** 2 + (yy - centre[1]) ** 2) / (2 * sigma ** 2)).astype(np.float32)


def _framed_pvg():
    """A PVG whose only curve is a skin-coloured frame near the border."""
    pvg = HierarchicalPVG(SIZE, SIZE)
    m = 3.0
    frame = [(m, m), (SIZE - 1 - m, m), (SIZE - 1 - m, SIZE - 1 - m), (m, SIZE - 1 - m), (m, m)]
    pvg.add_curve(frame, left=SKIN, right=SKIN, label="skin")
    return pvg


def _render(pvg, levels):
    system = rasterize(pvg, levels)
    return reference_solve(system.mask, system.values, system.laplacian)


def _inside(spec, point):
    return cv2.pointPolygonTest(spec.polygon.astype(np.float32).reshape(-1, 1, 2), point, False) > 0


@pytest.mark.parametrize("kind", ["highlight", "shadow"])
def test_drawn_blob_is_one_region_with_the_right_sign(kind):
    g = _blob()[:, :, None]
    if kind == "highlight":
        image = np.clip(SKIN + 0.2 * g, 0, 1)      # white shine on the skin
    else:
        image = np.clip(SKIN * (1 - 0.35 * g), 0, 1)  # shading darkens the albedo
    specs = extract_regions(highlights(image), shadows(image), image)
    assert len(specs) == 1
    spec = specs[0]
    assert spec.kind == kind
    assert _inside(spec, CENTRE)
    sign = 1 if kind == "highlight" else -1
    assert np.all(sign * spec.laplacian > 0)
    # Rendering DC + the region moves the blob the same way the photo does.
    pvg = _framed_pvg()
    add_regions(pvg, specs)
    flat = _render(pvg, "dc")
    lit = _render(pvg, "dc+hpr" if kind == "highlight" else "dc+spr")
    x, y = CENTRE
    change = lit[y, x] - flat[y, x]
    assert np.all(sign * change > 0.01)
    # ...and its effect stays local: far corners do not move.
    assert np.abs(lit[8:14, 8:14] - flat[8:14, 8:14]).max() < 0.01


def test_uniform_image_has_no_regions():
    image = np.broadcast_to(SKIN, (SIZE, SIZE, 3)).copy()
    assert extract_regions(highlights(image), shadows(image), image) == []


def test_at_most_max_regions():
    rng = np.random.default_rng(1)
    h = np.zeros((SIZE * 3, SIZE * 3), np.float32)
    s = np.zeros_like(h)
    for i in range(40):
        x, y = rng.integers(10, SIZE * 3 - 10, 2)
        target = h if i % 2 else s
        cv2.circle(target, (int(x), int(y)), 12, float(rng.uniform(0.3, 0.6)), -1)
    image = np.full(h.shape + (3,), 0.6, np.float32)
    specs = extract_regions(h, s, image)
    assert 2 <= len(specs) <= MAX_REGIONS
    assert {s.kind for s in specs} == {"highlight", "shadow"}
    assert len(extract_regions(h, s, image, max_regions=3)) == 3


def test_holes_are_kept():
    h = np.zeros((SIZE, SIZE), np.float32)
    cv2.circle(h, (48, 48), 30, 0.5, -1)
    cv2.circle(h, (48, 48), 12, 0.0, -1)
    image = np.full((SIZE, SIZE, 3), 0.6, np.float32)
    specs = extract_regions(h, np.zeros_like(h), image)
    assert len(specs) == 1 and len(specs[0].holes) == 1
    hole = specs[0].holes[0].astype(np.float32).reshape(-1, 1, 2)
    assert cv2.pointPolygonTest(hole, (48, 48), False) > 0
    assert _inside(specs[0], (48, 24)) and cv2.pointPolygonTest(hole, (48, 24), False) < 0


def test_support_limits_regions():
    g = _blob()
    image = np.clip(SKIN + 0.2 * g[:, :, None], 0, 1)
    support = np.zeros((SIZE, SIZE), bool)
    support[:, :20] = True          # the blob lies outside
    assert extract_regions(highlights(image), shadows(image), image, support=support) == []


def test_add_regions_sets_origin_and_unedited_render_is_unchanged():
    g = _blob()[:, :, None]
    image = np.clip(SKIN + 0.2 * g, 0, 1)
    specs = extract_regions(highlights(image), shadows(image), image)
    pvg = _framed_pvg()
    regions = add_regions(pvg, specs)
    assert regions[0].origin is not None
    np.testing.assert_allclose(regions[0].origin["laplacian"], specs[0].laplacian)
    residual = np.zeros((SIZE, SIZE, 3), np.float32)
    pvg.set_field("residual", residual)
    # rPR + regions with their origin compensated equals rPR alone.
    np.testing.assert_allclose(_render(pvg, "all"), _render(pvg, "base+top"), atol=1e-6)
    regions[0].scale_laplacian(2.0)   # an edit shows
    assert np.abs(_render(pvg, "all") - _render(pvg, "base+top")).max() > 0.01


def test_unit_response_solves_the_poisson_problem():
    rng = np.random.default_rng(0)
    f = rng.normal(size=(20, 30))
    r = unit_response(f)
    # Interior of the window: the 5-point Laplacian of r is f.
    lap = r[:-2, 1:-1] + r[2:, 1:-1] + r[1:-1, :-2] + r[1:-1, 2:] - 4 * r[1:-1, 1:-1]
    np.testing.assert_allclose(lap, f[1:-1, 1:-1], atol=1e-9)


@pytest.mark.parametrize("args, message", [
    ((np.zeros((10, 10)), np.zeros((10, 10)), np.zeros((10, 12, 3))), "highlight image"),
    ((np.zeros((10, 10)), np.zeros((9, 10)), np.zeros((10, 10, 3))), "shadow image"),
    ((np.zeros((10, 10)), np.zeros((10, 10)), np.zeros((10, 10))), "H×W×3"),
    ((np.full((10, 10), np.nan), np.zeros((10, 10)), np.zeros((10, 10, 3))), "finite"),
])
def test_bad_inputs(args, message):
    with pytest.raises(InputError, match=message):
        extract_regions(*args)


def test_shading_on_saturated_skin_gives_a_shadow():
    """I_s is zero on saturated skin; its shading still makes an sPR, darkening it."""
    skin = np.array([0.85, 0.45, 0.30], np.float32)
    g = _blob(sigma=10.0)[:, :, None]
    image = np.clip(skin * (1 - 0.3 * g), 0, 1).astype(np.float32)
    eye = image.copy()
    eye[14:18, 20:28] = (0.1, 0.1, 0.1)        # a dark feature of another colour
    specs = extract_regions(np.zeros((SIZE, SIZE), np.float32),
                            np.zeros((SIZE, SIZE), np.float32), eye)
    shadows_ = [s for s in specs if s.kind == "shadow"]
    assert len(shadows_) == 1
    assert _inside(shadows_[0], CENTRE) and not _inside(shadows_[0], (24, 16))
    assert np.all(shadows_[0].laplacian < 0)
    # flat skin has no shading, hence no shadow
    flat = np.broadcast_to(skin, (SIZE, SIZE, 3)).copy()
    assert extract_regions(np.zeros((SIZE, SIZE)), np.zeros((SIZE, SIZE)), flat) == []


def test_astronaut_gets_both_kinds(ctx):
    from skimage import data

    from pvgcl.vectorization import Vectorizer

    pvg = Vectorizer(ctx).run(data.astronaut())
    counts = pvg.counts()
    assert counts["hpr"] >= 1 and counts["spr"] >= 1
    assert counts["hpr"] + counts["spr"] <= MAX_REGIONS
    for region in pvg.regions:
        sign = 1 if region.kind == "highlight" else -1
        assert np.all(sign * np.asarray(region.laplacian) > 0)
