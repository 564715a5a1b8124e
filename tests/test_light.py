"""Soft lights: the rendered change is the light image g; edits scale and move it."""
import json
import zipfile

import numpy as np
import pytest

from pvgcl import HierarchicalPVG, InputError, Renderer, load, rasterize, save
from pvgcl.light import laplacian5, soft_kappa, soft_profile
from pvgcl.solver.reference import reference_solve

W, H = 96, 80
SKIN = (0.7, 0.5, 0.4)
SQUARE = [(30, 20), (54, 20), (54, 44), (30, 44)]


def _pvg():
    """A uniform skin PVG with curves crossing where the light will be."""
    pvg = HierarchicalPVG(W, H)
    pvg.add_curve([(2, 2), (W - 3, H - 3)], left=SKIN, right=SKIN)
    pvg.add_curve([(W - 3, 2), (2, H - 3)], left=SKIN, right=SKIN)
    return pvg


def _solve(pvg, levels=None):
    s = rasterize(pvg, levels)
    return reference_solve(s.mask, s.values, s.laplacian)


def _g(polygon, amplitude, feather):
    """The light image by its definition: the polygon's indicator blurred, peak 1."""
    y0, x0, m = soft_profile(polygon, (), feather, 1.0, (H, W))
    out = np.zeros((H, W, 3))
    out[y0:y0 + m.shape[0], x0:x0 + m.shape[1]] = m[..., None] * np.asarray(amplitude)
    return out


def test_profile_is_the_blurred_polygon_with_peak_one():
    import cv2
    y0, x0, m = soft_profile(SQUARE, (), 4.0, 1.0, None)
    assert m.max() == pytest.approx(1.0) and m.min() == 0.0
    box = np.zeros((200, 200), np.float32)
    box[20 - y0:45 - y0, 30 - x0:55 - x0] = 1.0         # pixels 30..54 × 20..44
    ref = cv2.GaussianBlur(box, (25, 25), 4.0, borderType=cv2.BORDER_CONSTANT)[:m.shape[0], :m.shape[1]]
    np.testing.assert_allclose(m, ref / ref.max(), atol=1e-5)
    # compact support: zero sum of its Laplacian
    assert abs(float(laplacian5(m).sum())) < 1e-4


def test_rendered_change_is_exactly_g_even_across_curves():
    pvg = _pvg()
    before = _solve(pvg)
    r = pvg.add_region(SQUARE, amplitude=(0.1, 0.08, 0.06), feather=5.0)
    change = _solve(pvg) - before
    np.testing.assert_allclose(change, _g(SQUARE, (0.1, 0.08, 0.06), 5.0), atol=1e-6)
    assert r.amplitude.tolist() == [0.1, 0.08, 0.06]


@pytest.mark.parametrize("k", [0.0, 0.5, 2.0, 3.0])
def test_scale_scales_the_rendered_change_by_k(k):
    pvg = _pvg()
    base = _solve(pvg, "base")
    r = pvg.add_region(SQUARE, amplitude=0.05, feather=6.0)
    once = _solve(pvg, "base+middle") - base
    r.scale_laplacian(k)
    np.testing.assert_allclose(_solve(pvg, "base+middle") - base, k * once, atol=1e-6)


def test_moving_moves_the_rendered_change():
    pvg = _pvg()
    base = _solve(pvg, "base")
    r = pvg.add_region(SQUARE, amplitude=0.08, feather=3.0)
    here = _solve(pvg, "base+middle") - base
    r.translate(12, 6)
    there = _solve(pvg, "base+middle") - base
    np.testing.assert_allclose(there[6:, 12:], here[:-6, :-12], atol=1e-6)
    # the old place went back to the skin: the change is the moved light alone
    np.testing.assert_allclose(there, _g(np.array(SQUARE) + (12, 6), 0.08, 3.0), atol=1e-6)


def test_edits_of_an_extracted_light_act_on_the_photo_by_exactly_their_difference():
    pvg = _pvg()
    rng = np.random.default_rng(2)
    pvg.set_field("residual", rng.normal(0, 1e-3, (H, W, 3)).astype(np.float32))
    photo = _solve(pvg)
    origin = {"profile": "soft", "polygon": SQUARE, "amplitude": 0.06, "feather": 4.0}
    r = pvg.add_region(SQUARE, amplitude=0.06, feather=4.0, origin=origin)
    np.testing.assert_allclose(_solve(pvg), photo, atol=1e-6)            # unedited: the photo
    r.scale_laplacian(0)
    np.testing.assert_allclose(_solve(pvg), photo - _g(SQUARE, 0.06, 4.0), atol=1e-6)
    r.scale_laplacian(0)
    r.set_amplitude(0.06)
    r.translate(20, 10)
    moved = np.array(SQUARE) + (20, 10)
    expect = photo - _g(SQUARE, 0.06, 4.0) + _g(moved, 0.06, 4.0)
    np.testing.assert_allclose(_solve(pvg), expect, atol=1e-6)


def test_paper_integral_converts_to_and_from_amplitude():
    pvg = _pvg()
    r = pvg.add_region(SQUARE, amplitude=0.1, feather=5.0)
    kappa = soft_kappa(np.asarray(SQUARE, float), (), 5.0)
    np.testing.assert_allclose(r.laplacian, 0.1 * kappa)
    # κ is the positive part of the paper's Laplacian −Δ₅ g per unit amplitude
    y0, x0, m = soft_profile(SQUARE, (), 5.0)
    assert kappa == pytest.approx(float(np.maximum(-laplacian5(m), 0).sum()), rel=1e-6)
    r.set_laplacian(2 * r.laplacian)
    np.testing.assert_allclose(r.amplitude, 0.2)
    twin = pvg.add_region(SQUARE, laplacian=0.1 * kappa, feather=5.0)
    np.testing.assert_allclose(twin.amplitude, 0.1)


def test_defaults_are_soft_and_gentle():
    pvg = _pvg()
    h = pvg.add_region(SQUARE)
    s = pvg.add_region(SQUARE, kind="shadow")
    assert h.profile == s.profile == "soft"
    assert h.amplitude.tolist() == [0.08] * 3 and s.amplitude.tolist() == [-0.08] * 3
    assert h.feather == pytest.approx(0.2 * np.hypot(24, 24))
    with pytest.raises(InputError, match="not both"):
        pvg.add_region(SQUARE, laplacian=1, amplitude=0.1)
    with pytest.raises(InputError, match="mesa"):
        pvg.add_region(SQUARE, amplitude=0.1, profile="mesa")
    with pytest.raises(InputError, match="feather"):
        pvg.add_region(SQUARE, feather=-1)


def test_copy_is_independent_and_selection():
    pvg = _pvg()
    a = pvg.add_region(SQUARE, amplitude=0.1, label="nose")
    pvg.add_region([(60, 50), (80, 50), (70, 70)], kind="shadow", label="skin")
    twin = pvg.copy()
    twin.regions[0].scale_laplacian(0)
    twin.remove_region(twin.regions[1])
    twin.curves[0].set_colors(left=(0, 0, 0))
    assert a.amplitude.tolist() == [0.1] * 3 and len(pvg.regions) == 2
    assert pvg.curves[0].left[0].tolist() == list(SKIN)
    assert pvg.regions_by(kind="shadow")[0].label == "skin"
    assert pvg.regions_by(label="nose") == (a,)
    assert pvg.regions_at(42, 32) == (a,) and pvg.regions_at(5, 75) == ()
    assert pvg.regions_at(70, 58)[0].kind == "shadow"


def test_renderer_warm_rerender_follows_light_edits():
    pvg = _pvg()
    r = pvg.add_region(SQUARE, amplitude=0.1, feather=4.0)
    renderer = Renderer(pvg)
    renderer.render()
    for edit in (lambda: r.scale_laplacian(2), lambda: r.translate(10, 5),
                 lambda: r.set_polygon([(10, 10), (30, 12), (20, 30)], feather=3.0)):
        edit()
        img = renderer.render()
        assert renderer.last_stats["warm"] and "middle" in renderer.last_stats["rasterized"]
        assert np.abs(img - np.clip(_solve(pvg), 0, 1)).max() <= 0.5 / 255


def test_save_load_keeps_soft_lights_and_version_1_mesas_load(tmp_path):
    pvg = _pvg()
    origin = {"profile": "soft", "polygon": SQUARE, "amplitude": (0.05, 0.04, 0.03), "feather": 4.5}
    pvg.add_region(SQUARE, amplitude=(0.06, 0.05, 0.04), feather=4.5, origin=origin)
    save(pvg, tmp_path / "soft.pvg")
    back = load(tmp_path / "soft.pvg")
    a, b = pvg.regions[0], back.regions[0]
    assert b.profile == "soft" and b.feather == 4.5 and b.amplitude.tolist() == a.amplitude.tolist()
    assert b.origin["profile"] == "soft" and b.origin["amplitude"].tolist() == [0.05, 0.04, 0.03]
    np.testing.assert_array_equal(_solve(back), _solve(pvg))
    # a version-1 manifest: regions have no profile, P and delta (the paper's mesa)
    old = {"format": "pvgcl.pvg", "version": 1, "width": W, "height": H, "metadata": {},
           "curves": [{"points": [[2, 2], [90, 70]], "left": list(SKIN), "right": list(SKIN)}],
           "regions": [{"polygon": SQUARE, "laplacian": [5, 5, 5], "kind": "highlight",
                        "blend": "dodge", "opacity": 1.0, "delta": 2.0, "label": None,
                        "origin": {"polygon": SQUARE, "laplacian": [4, 4, 4], "opacity": 1.0,
                                   "delta": None}}],
           "fields": {}}
    path = tmp_path / "v1.pvg"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("manifest.json", json.dumps(old))
    v1 = load(path)
    r = v1.regions[0]
    assert r.profile == "mesa" and r.laplacian.tolist() == [5, 5, 5] and r.delta == 2.0
    assert r.origin["profile"] == "mesa" and r.origin["laplacian"].tolist() == [4, 4, 4]
