import io
import json
import os
import time
import zipfile

import cv2
import numpy as np
import pytest

import pvgcl
from pvgcl import HierarchicalPVG, PVGFormatError
from pvgcl.io.pvgfile import (FIELD_STEP, decode_field, dequantize, encode_field, field_potential,
                               load, save)
from pvgcl.io.fieldcodec import FINE_STEP
from pvgcl.laplacian import laplacian_numpy


def sample_pvg(h=48, w=64, seed=0):
    rng = np.random.default_rng(seed)
    pvg = HierarchicalPVG(w, h)
    pvg.add_curve([(1, 1), (30, 40), (60, 3)], left=(0.9, 0.1, 0.2),
                  right=[(0, 0, 1), (0, 1, 0), (0.25, 0.5, 0.75)], label="hair", in_mask=False)
    t = np.linspace(0, 2 * np.pi, 30)
    loop = np.c_[32 + 10 * np.cos(t), 24 + 10 * np.sin(t)]
    loop[-1] = loop[0]
    pvg.add_curve(loop, left=(1, 1, 1), right=(0, 0, 0), label="eye", side_labels=("eye", "skin"))
    poly = [(5, 5), (25, 5), (25, 25), (5, 25)]
    pvg.add_region(poly, laplacian=(20, 10, -5), kind="highlight", opacity=0.7, holes=[[(10, 10), (15, 10), (15, 15)]],
                   origin={"polygon": poly, "laplacian": (18, 9, -4), "opacity": 1.0})
    pvg.add_region([(40, 30), (60, 30), (50, 45)], laplacian=-7, kind="shadow", blend="alpha", delta=2.5)
    smooth = np.cumsum(np.cumsum(rng.normal(0, 0.002, (h, w, 3)), 0), 1)
    pvg.set_field("residual", laplacian_numpy(smooth + rng.random((h, w, 3)) * 0.3),
                  boundary=rng.normal(0, 0.05, (h, w, 3)))
    pvg.set_field("fine", laplacian_numpy(rng.random((h, w, 3)) * 0.05), enabled=False, coefficient=0.5)
    pvg.metadata = {"source": "test", "stages": {"retouch": "auto"}}
    return pvg


def test_primitives_round_trip_exactly(tmp_path):
    pvg = sample_pvg()
    path = tmp_path / "a.pvg"
    save(pvg, path)
    back = load(path)
    assert (back.width, back.height, back.metadata) == (64, 48, pvg.metadata)
    for a, b in zip(pvg.curves, back.curves):
        assert np.array_equal(a.points, b.points) and np.array_equal(a.left, b.left)
        assert np.array_equal(a.right, b.right) and (a.label, a.in_mask) == (b.label, b.in_mask)
        assert a.side_labels == b.side_labels
    for a, b in zip(pvg.regions, back.regions):
        assert np.array_equal(a.polygon, b.polygon) and np.array_equal(a.laplacian, b.laplacian)
        assert (a.kind, a.blend, a.opacity, a.delta) == (b.kind, b.blend, b.opacity, b.delta)
        assert len(a.holes) == len(b.holes)
        assert (a.origin is None) == (b.origin is None)
    assert back.regions[0].origin["laplacian"].tolist() == [18, 9, -4]
    assert back.fields["fine"].enabled is False and back.fields["fine"].coefficient == 0.5
    assert back.fields["fine"].boundary is None
    err = np.abs(back.fields["residual"].boundary - pvg.fields["residual"].boundary).max()
    assert err <= 0.5 / 8160 + 1e-6


def test_field_potential_is_exact_and_quantization_bounded():
    rng = np.random.default_rng(3)
    f = laplacian_numpy(rng.random((33, 47, 3))) + 0.01  # a non-zero mean too
    phi, mean = field_potential(f)
    assert np.allclose(laplacian_numpy(phi) + mean, f, atol=1e-10)
    d, mean = encode_field(f)
    assert d.dtype == np.int16
    # the decoded field is the Laplacian of a potential within step/2 of the exact one
    assert np.abs(dequantize(d, FIELD_STEP) - phi).max() <= FIELD_STEP / 2 + 1e-12
    assert np.abs(decode_field(d, mean) - f).max() <= 8 * FIELD_STEP / 2 + 1e-6


def test_metadata_with_a_reference_cycle_or_too_deep_is_refused_by_name(tmp_path):
    pvg = sample_pvg()
    loop: dict = {"a": 1}
    loop["self"] = loop
    pvg.metadata = {"loop": loop}
    with pytest.raises(pvgcl.InputError,
                       match="metadata cannot be stored as JSON: Circular reference detected"):
        save(pvg, tmp_path / "a.pvg")
    deep: list = []
    for _ in range(100_000):
        deep = [deep]
    pvg.metadata = {"deep": deep}
    with pytest.raises(pvgcl.InputError, match="metadata nests too deeply"):
        save(pvg, tmp_path / "a.pvg")
    assert os.listdir(tmp_path) == []


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path):
    path = tmp_path / "a.pvg"
    save(sample_pvg(), path)
    before = path.read_bytes()
    bad = sample_pvg()
    bad.metadata = {"not json": object()}
    with pytest.raises(pvgcl.InputError, match="cannot be stored as JSON"):
        save(bad, path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["a.pvg"]


def _zip(tmp_path, members, name="bad.pvg"):
    path = tmp_path / name
    with zipfile.ZipFile(path, "w") as zf:
        for member, data in members.items():
            zf.writestr(member, data)
    return path


def _manifest(tmp_path, edit):
    path = tmp_path / "good.pvg"
    save(sample_pvg(), path)
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    manifest = json.loads(members["manifest.json"])
    edit(manifest, members)
    members["manifest.json"] = json.dumps(manifest)
    return _zip(tmp_path, members)


def _raw(tmp_path, data):
    path = tmp_path / "raw.pvg"
    path.write_bytes(data)
    return path


def _npy(array):
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def _set(key, value):
    def edit(m, members):
        m[key] = value
    return edit


GRID_MEMBER = "fields/residual_boundary.npy"  # sample_pvg's boundary follows no rule


def _field_member(array):
    def edit(m, members):
        members[GRID_MEMBER] = _npy(array)
    return edit


MALFORMED = {
    "empty": (lambda tmp: _raw(tmp, b""), "is empty"),
    "random bytes": (lambda tmp: _raw(tmp, os.urandom(4096)), "not a readable .pvg file"),
    "no manifest": (lambda tmp: _zip(tmp, {"x.txt": "hi"}), "has no manifest.json member"),
    "bad json": (lambda tmp: _zip(tmp, {"manifest.json": "{nope"}), "manifest is not valid JSON"),
    "not an object": (lambda tmp: _zip(tmp, {"manifest.json": "[1, 2]"}), "must be a JSON object"),
    "other format": (lambda tmp: _manifest(tmp, _set("format", "svg")), "format is 'svg'"),
    "unknown version": (lambda tmp: _manifest(tmp, _set("version", 99)), "unsupported .pvg version 99"),
    "absurd size": (lambda tmp: _manifest(tmp, _set("width", 10 ** 9)), "invalid size in the manifest"),
    "negative size": (lambda tmp: _manifest(tmp, _set("height", -3)), "invalid size in the manifest"),
    "curves not a list": (lambda tmp: _manifest(tmp, _set("curves", {"a": 1})), "'curves' must be a JSON array"),
    "curve without points": (lambda tmp: _manifest(tmp, lambda m, _: m["curves"][0].pop("points")),
                             "curve 0: missing 'points'"),
    "curve colour out of range": (
        lambda tmp: _manifest(tmp, lambda m, _: m["curves"][1].__setitem__("left", [2, 0, 0])),
        "curve 1: left colours must be float RGB in [0, 1]"),
    "region bad kind": (lambda tmp: _manifest(tmp, lambda m, _: m["regions"][1].__setitem__("kind", "x")),
                        "region 1: kind must be one of"),
    "missing field member": (lambda tmp: _manifest(tmp, lambda m, members: members.pop("fields/sum.img")),
                             "has no fields/sum.img member"),
    "field image not an image": (
        lambda tmp: _manifest(tmp, lambda m, members: members.__setitem__("fields/split.img", b"RIFFjunk")),
        "not a readable WebP"),
    "field image of another size": (
        lambda tmp: _manifest(tmp, lambda m, members: members.__setitem__("fields/split.img", _webp(40, 30))),
        "a field image is 30×40 RGB, the manifest says 64×48 RGB"),
    "unknown codec": (lambda tmp: _manifest(tmp, lambda m, _: m["top"]["sum"].__setitem__("codec", "gif")),
                      "unknown image codec 'gif'"),
    "unknown boundary rule": (
        lambda tmp: _manifest(tmp, lambda m, _: m["fields"]["fine"].__setitem__(
            "boundary", {"rule": "magic", "constant": [0, 0, 0]})),
        "unknown boundary rule 'magic'"),
    "pickled object array": (lambda tmp: _manifest(tmp, _field_member(np.array([{"a": 1}] * 9216, dtype=object)
                                                                      .reshape(48, 64, 3))),
                             "holds Python objects (a pickle)"),
    "float field": (lambda tmp: _manifest(tmp, _field_member(np.zeros((48, 64, 3), np.float32))),
                    "has dtype float32"),
    "shape mismatch": (lambda tmp: _manifest(tmp, _field_member(np.zeros((48, 63, 3), np.int16))),
                       "has shape (48, 63, 3), the manifest says (48, 64, 3)"),
    "unknown field": (lambda tmp: _manifest(tmp, lambda m, _: m["fields"].__setitem__("extra", {})),
                      "unknown field 'extra'"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_files_raise_format_errors_quickly(tmp_path, case):
    make, message = MALFORMED[case]
    path = make(tmp_path)
    start = time.perf_counter()
    with pytest.raises(PVGFormatError) as info:
        load(path)
    assert time.perf_counter() - start < 1.0
    assert message in str(info.value)


def test_truncated_file_is_a_format_error(tmp_path):
    path = tmp_path / "a.pvg"
    save(sample_pvg(), path)
    data = path.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 30):
        (tmp_path / "t.pvg").write_bytes(data[:cut])
        with pytest.raises(PVGFormatError):
            load(tmp_path / "t.pvg")


def _webp(h, w):
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(np.zeros((h, w, 3), np.uint8)).save(buffer, "WEBP", lossless=True)
    return buffer.getvalue()


def test_truncated_array_member(tmp_path):
    path = _manifest(tmp_path, lambda m, members: members.__setitem__(
        GRID_MEMBER, members[GRID_MEMBER][:-100]))
    with pytest.raises(PVGFormatError, match=f"{GRID_MEMBER} is truncated"):
        load(path)


def test_declared_huge_member_is_refused_before_reading(tmp_path):
    # A zip bomb: a tiny compressed member that inflates to far more than a field of this size.
    path = _manifest(tmp_path, lambda m, members: members.__setitem__(
        GRID_MEMBER, _npy(np.zeros((48, 64, 3), np.int16)) + bytes(50_000_000)))
    with pytest.raises(PVGFormatError, match="too many for a"):
        load(path)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "nope.pvg")
    with pytest.raises(PVGFormatError, match="is a folder"):
        load(tmp_path)


def _synthetic_photo_pvg():
    from pvgcl.solver.synthetic import synthetic_pvg
    rng = np.random.default_rng(5)
    pvg = synthetic_pvg(160, 128, seed=3, n_regions=4)
    photo = np.clip(np.cumsum(np.cumsum(rng.normal(0, 0.004, (128, 160, 3)), 0), 1) + 0.5
                    + rng.normal(0, 0.05, (128, 160, 3)), 0, 1)
    detail = rng.normal(0, 0.03, (128, 160, 3))
    pvg.set_field("residual", laplacian_numpy(photo), boundary=photo - 0.5)
    pvg.set_field("fine", laplacian_numpy(detail), boundary=detail)
    return pvg


def _solve(pvg, levels):
    from pvgcl.solver import reference_solve
    system = pvgcl.rasterize(pvg, levels)
    return reference_solve(system.mask, system.values, system.laplacian)


def test_save_load_render_within_the_documented_bounds(tmp_path):
    """Base + top and all levels: within FINE_STEP/2 (the sum image's step); the
    fine/residual split within its own step at quality 100 (checked with a direct solve)."""
    pvg = _synthetic_photo_pvg()
    save(pvg, tmp_path / "r.pvg", quality=100)
    back = load(tmp_path / "r.pvg")
    with zipfile.ZipFile(tmp_path / "r.pvg") as zf:
        top = json.loads(zf.read("manifest.json"))["top"]
    assert top["sum"]["codec"] == "png16"  # DCT potentials are not on the 8-bit grid
    sum_bound = FINE_STEP / 2 + 5e-6  # and float32 rounding
    for levels in (None, "base+top", "base+middle"):
        assert np.abs(_solve(pvg, levels) - _solve(back, levels)).max() <= sum_bound, levels
    split_bound = top["split"]["step"] / 2 + sum_bound
    assert np.abs(_solve(pvg, "dc,rpr") - _solve(back, "dc,rpr")).max() <= split_bound
    # and through the OpenCL renderer, clamped, as a user sees it
    assert np.abs(pvgcl.render(pvg) - pvgcl.render(back)).max() <= 0.5 / 255


def test_photo_fields_are_stored_as_the_photo_bit_for_bit(tmp_path):
    """Fields with their potentials (as the vectorizer sets them) on the 8-bit grid:
    the sum image is the photo, WebP lossless, and base + top renders it exactly."""
    pvg, photo, _ = _photo_pvg()
    save(pvg, tmp_path / "p.pvg")
    with zipfile.ZipFile(tmp_path / "p.pvg") as zf:
        manifest = json.loads(zf.read("manifest.json"))
        assert manifest["version"] == 2 and manifest["top"]["sum"]["codec"] == "webp"
        assert {f["boundary"]["rule"] for f in manifest["fields"].values()} == {"potential", "nearest"}
        stored = np.asarray(Image_open(zf.read("fields/sum.img")))
    offset = np.asarray(manifest["top"]["sum"]["offset"])
    assert np.array_equal(stored, np.rint(photo * 255 + offset))
    back = load(tmp_path / "p.pvg")
    assert np.abs(_solve(back, "base+top") - photo).max() <= 1e-4
    assert np.abs(_solve(back, "base+top") - _solve(pvg, "base+top")).max() <= 1e-4
    # a loaded file saves to the same images again (its potentials are kept)
    save(back, tmp_path / "again.pvg")
    with zipfile.ZipFile(tmp_path / "p.pvg") as a, zipfile.ZipFile(tmp_path / "again.pvg") as b:
        assert a.read("fields/sum.img") == b.read("fields/sum.img")


def _photo_pvg(smooth_retouch=False):
    """A PVG with the vectorizer's top fields of an 8-bit 'photo'."""
    import cv2
    from pvgcl.rasterize import rasterize_base
    from pvgcl.solver.synthetic import synthetic_pvg
    from pvgcl.vectorization.fields import top_fields
    rng = np.random.default_rng(2)
    pvg = synthetic_pvg(96, 80, seed=1, n_regions=2)
    smooth = cv2.GaussianBlur(rng.random((80, 96, 3)).astype(np.float32), (0, 0), 6)
    photo = np.rint(255 * (smooth if smooth_retouch else rng.random((80, 96, 3)))) / 255
    photo = photo.astype(np.float32)
    image_rh = photo * 0.9 + 0.05 if smooth_retouch else cv2.GaussianBlur(photo, (0, 0), 2)
    mask, values = rasterize_base(pvg)
    top_fields(photo, image_rh, mask, values).add_to(pvg)
    return pvg, photo, image_rh


def Image_open(data):
    from PIL import Image
    return Image.open(io.BytesIO(data)).convert("RGB")


V1_SAMPLE = os.path.join(os.path.dirname(__file__), "data", "sample_v1.pvg")


def test_version_1_files_still_load_and_agree(tmp_path):
    """tests/data/sample_v1.pvg was written by the version-1 writer from sample_pvg()."""
    pvg, back = sample_pvg(), load(V1_SAMPLE)
    for a, b in zip(pvg.curves, back.curves):
        assert np.array_equal(a.points, b.points) and np.array_equal(a.left, b.left)
    for name in ("fine", "residual"):
        # v1 bound: the Laplacian of a potential within step/2 (8 neighbours' worth)
        err = np.abs(back.fields[name].laplacian - pvg.fields[name].laplacian).max()
        assert err <= 8 * FIELD_STEP / 2 + 1e-5, name
    assert back.fields["fine"].coefficient == 0.5 and back.fields["fine"].enabled is False
    # v1 -> v2 -> load renders the same
    save(back, tmp_path / "v2.pvg")
    again = load(tmp_path / "v2.pvg")
    with zipfile.ZipFile(tmp_path / "v2.pvg") as zf:
        split = json.loads(zf.read("manifest.json"))["top"]["split"]
    assert "lossy_rms" not in split  # white-noise fields: a lossy split would be too far off
    # fine is disabled, so these show the split; boundaries stored as grids: the
    # maximum principle doubles the potentials' error
    for levels in ("base+top", "dc,rpr"):
        err = np.abs(_solve(back, levels) - _solve(again, levels)).max()
        assert err <= FINE_STEP + split["step"] + 1e-5, levels


def test_boundary_rules_are_found_where_they_hold_and_only_there():
    from pvgcl.io.fieldcodec import RULE_TOLERANCE, apply_rule, boundary_rule
    from pvgcl.vectorization.fields import nearest_fill
    rng = np.random.default_rng(5)
    shape = (90, 80, 3)
    p = rng.random(shape).astype(np.float32)
    values = rng.random(shape).astype(np.float32)
    mask = rng.random(shape[:2]) < 0.04
    c = np.array([0.01, -0.02, 0.03])
    b = nearest_fill(p - values + c.astype(np.float32), mask)
    rule = boundary_rule(b, p, mask, values)
    assert rule["rule"] == "nearest" and np.allclose(rule["constant"], c, atol=1e-6)
    rebuilt = apply_rule(rule, p, lambda: (mask, values), nearest_fill)
    assert np.abs(rebuilt - b).max() <= RULE_TOLERANCE
    off = np.argwhere(~mask)[len(np.argwhere(~mask)) // 2]
    b[off[0], off[1], 1] += 10 * RULE_TOLERANCE     # one pixel the rule does not rebuild
    assert boundary_rule(b, p, mask, values) is None
    shifted = (p + c.astype(np.float32))
    assert boundary_rule(shifted, p, mask, values)["rule"] == "potential"
    # the vectorizer's case: b is p − values on the curve pixels, exactly
    exact = nearest_fill(cv2.subtract(p, values), mask)
    exact[~mask] += 1e-6                        # off the curve pixels: within the tolerance
    expected = cv2.mean(cv2.subtract(exact, cv2.subtract(p, values)), mask=mask.view(np.uint8))
    assert boundary_rule(exact, p, mask, values) == {"rule": "nearest",
                                                     "constant": list(expected[:3])}
    exact[~mask] += 1e-3
    assert boundary_rule(exact, p, mask, values) is None


@pytest.mark.parametrize("quality", [50, 90, 98])
def test_the_writer_decodes_its_lossy_split_as_the_loader_does(quality):
    """save's RMS check decodes the split with OpenCV; load with Pillow: the same pixels."""
    from pvgcl.io.fieldcodec import _decode_own_webp, _read_webp, _webp
    rng = np.random.default_rng(quality)
    smooth = cv2.GaussianBlur(rng.random((120, 90, 3)).astype(np.float32), (0, 0), 3)
    image = np.clip(smooth * 255 + rng.normal(0, 8, smooth.shape), 0, 255).astype(np.uint8)
    data = _webp(image, quality)
    assert np.array_equal(_decode_own_webp(data), _read_webp(data, image.shape))


def test_lossy_split_of_a_photo_detail_keeps_base_plus_top_exact(tmp_path):
    """A smooth retouch difference is coded lossy; its RMS error is as recorded
    and within SPLIT_RMS_LIMIT; base + top does not change at all."""
    from pvgcl.io.fieldcodec import SPLIT_RMS_LIMIT
    pvg, photo, image_rh = _photo_pvg(smooth_retouch=True)
    save(pvg, tmp_path / "q.pvg")
    with zipfile.ZipFile(tmp_path / "q.pvg") as zf:
        split = json.loads(zf.read("manifest.json"))["top"]["split"]
    back = load(tmp_path / "q.pvg")
    assert 0 < split["lossy_rms"] <= SPLIT_RMS_LIMIT and split["quality"] in (90, 95, 98)
    err = back.fields["fine"].potential - (photo - image_rh)
    assert abs(np.sqrt(np.mean(err.astype(np.float64) ** 2)) - split["lossy_rms"]) < 1e-6
    assert np.abs(_solve(back, "base+top") - photo).max() <= 1e-4
    rms = np.sqrt(np.mean((_solve(back, "dc,rpr") - _solve(pvg, "dc,rpr")) ** 2))
    assert rms <= 2 * SPLIT_RMS_LIMIT


def rasterize_pair(a, b, levels):
    return pvgcl.rasterize(a, levels), pvgcl.rasterize(b, levels)


def test_written_files_get_ordinary_permissions(tmp_path):
    path = tmp_path / "p.pvg"
    old = os.umask(0o022)
    try:
        save(sample_pvg(), path)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644
    path.chmod(0o640)
    save(sample_pvg(), path)  # replacing keeps the existing file's mode
    assert path.stat().st_mode & 0o777 == 0o640


def test_bytes_per_level_add_up_to_the_file(tmp_path):
    from pvgcl.io.pvgfile import level_bytes
    path = tmp_path / "a.pvg"
    save(sample_pvg(), path)
    sizes = level_bytes(path)
    assert sum(sizes.values()) == path.stat().st_size
    with zipfile.ZipFile(path) as zf:
        fields = sum(i.compress_size for i in zf.infolist() if i.filename.startswith("fields/"))
    assert sizes["top"] > fields and sizes["base"] > 0 and sizes["middle"] > 0


@pytest.mark.parametrize("quality", [0, 101, 9.5, True])
def test_quality_is_checked(tmp_path, quality):
    with pytest.raises(pvgcl.InputError, match="quality must be an integer from 1 to 100"):
        save(sample_pvg(), tmp_path / "a.pvg", quality=quality)


def test_fields_far_beyond_colours_still_round_trip(tmp_path):
    """A potential spanning more than 16 colour units leaves 16-bit PNG for 32-bit integers."""
    rng = np.random.default_rng(4)
    pvg = HierarchicalPVG(40, 30)
    pvg.add_curve([(1, 1), (30, 20)], left=(1, 0, 0), right=(0, 0, 1))
    big = np.cumsum(rng.normal(0, 3, (30, 40, 3)), axis=1)  # tens of colour units
    pvg.set_field("residual", laplacian_numpy(big))
    save(pvg, tmp_path / "big.pvg")
    with zipfile.ZipFile(tmp_path / "big.pvg") as zf:
        assert json.loads(zf.read("manifest.json"))["top"]["sum"]["codec"] == "npy32"
    back = load(tmp_path / "big.pvg")
    assert np.abs(_solve(back, "base+top") - _solve(pvg, "base+top")).max() <= FINE_STEP / 2 + 1e-4


def _manifest_of(tmp_path, text: bytes):
    from pvgcl.io.manifest import MANIFEST, read_manifest
    path = tmp_path / "m.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr(MANIFEST, text)
    with zipfile.ZipFile(path) as zf:
        return read_manifest(zf)


@pytest.mark.parametrize("text, message", [
    (b'{"a": "' + b"[" * 40 + b'"}', None),                  # brackets in a string: no nesting
    (b'{"a": ' + b"[" * 32 + b"]" * 32 + b"}", None),         # depth 33, the deepest empty
    (b'{"a": ' + b"[" * 32 + b"1" + b"]" * 32 + b"}", "more than 32 levels deep"),
    (b'{"a": [' + b"9" * 20 + b", 1.5e99, -2E-99]}", None),
    (b'{"a": [' + b"9" * 21 + b"]}", "integer of 21 digits"),
    (b'{"a": [2e308]}', "too large for a float"),
    (b'{"a": [' + b"9" * 25 + b".5]}", None),                # long, but a finite float
])
def test_manifest_bounds_with_and_without_the_text_prefilters(tmp_path, text, message):
    """The parse skips its per-value hooks and depth walk only where the raw
    text shows they cannot refuse: the same verdicts and values either way."""
    if message is None:
        assert _manifest_of(tmp_path, text) == json.loads(text)
    else:
        with pytest.raises(PVGFormatError, match=message):
            _manifest_of(tmp_path, text)


def test_manifest_curves_write_whole_points_as_integers_and_constant_sides_once(tmp_path):
    pvg = HierarchicalPVG(20, 20)
    pvg.add_curve([[0, 0], [1.5, 2]], [[0.1, 0.2, 0.3]] * 2, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    pvg.add_curve([[0, 0], [3, 2], [4, 4]], [[0.1, 0.2, 0.3]] * 3, [[0.2, 0.2, 0.3]] * 3)
    pvg.add_curve([[5, 5], [6, 7.25]], [[0.5, 0.5, 0.5], [0.5, 0.5, 0.25]], [[0, 0, 0]] * 2)
    path = tmp_path / "c.pvg"
    save(pvg, path)
    with zipfile.ZipFile(path) as zf:
        entries = json.loads(zf.read("manifest.json"))["curves"]
    assert [e["points"] for e in entries] == [[[0, 0], [1.5, 2]], [[0, 0], [3, 2], [4, 4]],
                                              [[5, 5], [6, 7.25]]]
    assert isinstance(entries[1]["points"][1][0], int) and isinstance(entries[0]["points"][0][0], float)
    assert entries[0]["left"] == [0.1, 0.2, 0.3] and entries[0]["right"] == [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
    assert entries[1]["right"] == [0.2, 0.2, 0.3] and entries[2]["right"] == [0, 0, 0]
    assert entries[2]["left"] == [[0.5, 0.5, 0.5], [0.5, 0.5, 0.25]]
    back = load(path)
    for a, b in zip(pvg.curves, back.curves):
        for name in ("points", "left", "right"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
