"""Hostile files (issue 13): long curves and many primitives, JSON amplification,
malformed content, mutated manifests; each bounded in time and memory.

Every case must end in a clear one-line error (``InputError``,
``PVGFormatError``, ``DeviceError``; the CLI's ``pvgcl: error: …`` and exit 2)
or a correct result: no crash, no big allocation, no overwritten input, no
leaked temporary.  Where memory is the point, the peak is measured
(``tracemalloc`` for NumPy and Python allocations).
"""
from __future__ import annotations

import io
import json
import os
import re
import time
import zipfile

import numpy as np
import pytest

import pvgcl
from pvgcl import HierarchicalPVG, InputError, PVGFormatError
from pvgcl.cli import main
from pvgcl.rasterize import rasterize_base
from hostile_cases import MiB, curve_entry, manifest_with, peak_memory, region_entry, write_pvg


# ----------------------------------------------- 1. curve length and counts
def test_long_curve_is_clipped_to_the_image_and_costs_no_memory():
    pvg = HierarchicalPVG(256, 256)
    pvg.add_curve([(5, 5), (1e6, 5), (1e6, 100), (-1e6, 100)], left=(1, 0, 0), right=(0, 0, 1))
    with peak_memory() as m:
        mask, values = rasterize_base(pvg)
    assert m.peak < 20 * MiB
    # both sides of y = 5 (from x = 5) and of y = 100 (all across), nothing else
    assert set(np.flatnonzero(mask.any(axis=1))) == {4, 6, 99, 101}
    assert mask[99].all() and mask[101].all() and mask[4, 5:].all() and not mask[4, :3].any()


def test_clipping_gives_exactly_the_unclipped_pixels():
    """Independent reference: the same curves on a grid big enough to hold
    them whole, cropped to the small grid."""
    rng = np.random.default_rng(3)
    big, small = HierarchicalPVG(1400, 1400), HierarchicalPVG(120, 90)
    for _ in range(12):
        pts = rng.uniform(-10, 1300, size=(int(rng.integers(2, 6)), 2))
        pts[0] = rng.uniform(0, 90, 2)          # start inside the small grid
        left, right = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
        for pvg in (big, small):
            pvg.add_curve(pts, left=left, right=right)
    ref_mask, ref_values = rasterize_base(big)
    mask, values = rasterize_base(small)
    assert np.array_equal(mask, ref_mask[:90, :120])
    assert np.array_equal(values, ref_values[:90, :120])


def test_coordinates_beyond_the_limit_are_refused():
    pvg = HierarchicalPVG(64, 64)
    for x in (1e8, 1e12, 1e308):
        with pytest.raises(InputError, match=r"points must lie within ±1\.04858e\+06"):
            pvg.add_curve([(5, 5), (x, 5)], left=(1, 0, 0), right=(0, 0, 1))


def test_too_much_sampling_work_is_refused_before_allocating():
    pvg = HierarchicalPVG(64, 64)
    zigzag = [(x % 2 * 63.0, y * 0.05) for y, x in enumerate(range(1200))]
    for _ in range(40):
        pvg.add_curve(zigzag, left=(1, 0, 0), right=(0, 0, 1))
    with peak_memory() as m, pytest.raises(InputError, match="samples on this 64×64 render"):
        rasterize_base(pvg)
    assert m.peak < 50 * MiB


def test_files_with_too_many_primitives_are_refused_before_building(tmp_path, monkeypatch):
    import pvgcl.io.manifest as manifest
    assert (manifest.MAX_CURVES, manifest.MAX_REGIONS, manifest.MAX_VERTICES) == (
        100_000, 10_000, 4_000_000)                  # the documented limits
    monkeypatch.setattr(manifest, "MAX_CURVES", 10)
    monkeypatch.setattr(manifest, "MAX_VERTICES", 100)
    built = []
    monkeypatch.setattr(HierarchicalPVG, "add_curve", lambda *a, **k: built.append(a))
    path = write_pvg(tmp_path / "many.pvg", manifest_with(curves=[curve_entry([[0, 0], [1, 1]])] * 11))
    with pytest.raises(PVGFormatError, match="11 curves, more than the limit of 10"):
        pvgcl.load(path)
    path = write_pvg(tmp_path / "long.pvg", manifest_with(curves=[curve_entry([[0, 0]] * 101)]))
    with pytest.raises(PVGFormatError, match="101 vertices, more than the limit of 100"):
        pvgcl.load(path)
    assert not built


def test_pvgcl_info_on_a_far_curve_is_quick(tmp_path, capsys):
    path = write_pvg(tmp_path / "far.pvg", manifest_with(curves=[curve_entry([[5, 5], [1e6, 5]])]))
    assert main(["info", str(path)]) == 0
    assert "1 diffusion curves" in capsys.readouterr().out


# ---------------------------------------------- 3. JSON amplification
def test_an_oversized_manifest_is_refused_from_its_declared_size(tmp_path):
    from pvgcl.io.manifest import MAX_MANIFEST_BYTES
    text = b"[" + b"{}," * (MAX_MANIFEST_BYTES // 3) + b"{}]"
    path = write_pvg(tmp_path / "big.pvg", None, raw_manifest=text)
    assert path.stat().st_size < 1 * MiB
    with peak_memory() as m, pytest.raises(PVGFormatError, match="more than the .* allowed"):
        pvgcl.load(path)
    assert m.peak < 20 * MiB


@pytest.mark.parametrize("unit", [b"{},", b"[],", b"0,"])
def test_many_small_values_are_refused_before_parsing(tmp_path, unit):
    from pvgcl.io.manifest import MAX_JSON_VALUES
    body = unit * (MAX_JSON_VALUES + 10)
    text = b'{"format": "pvgcl.pvg", "metadata": {"x": [' + body + b'0]}}'
    path = write_pvg(tmp_path / "values.pvg", None, raw_manifest=text)
    with peak_memory() as m, pytest.raises(PVGFormatError, match="JSON values, more than"):
        pvgcl.load(path)
    assert m.peak < 3 * len(text) + 20 * MiB        # the bytes, never the parsed objects


@pytest.mark.parametrize("text, message", [
    (b'{"width": ' + b"9" * 400 + b"}", "integer of 400 digits"),
    (b'{"width": ' + b"9" * 5000 + b"}", "integer of 5000 digits"),
    (b'{"width": 1e400}', "too large for a float"),
    (b'{"width": Infinity}', "Infinity, which is not a JSON number"),
    (b'{"width": NaN}', "NaN, which is not a JSON number"),
    (b'{"metadata": ' + b"[" * 5000 + b"]" * 5000 + b"}", "nests arrays or objects too deeply"),
    (b'{"metadata": ' + b"[" * 40 + b"]" * 40 + b"}", "more than 32 levels deep"),
])
def test_hostile_json_numbers_and_nesting(tmp_path, text, message):
    path = write_pvg(tmp_path / "json.pvg", None, raw_manifest=text)
    with pytest.raises(PVGFormatError, match=message):
        pvgcl.load(path)


def test_a_large_real_pvg_is_far_inside_the_limits(tmp_path):
    """4× the curves of a vectorized 1024² portrait (~300 curves of ~12
    vertices, per-vertex colours), 40 regions: it round-trips, and its
    manifest uses under 1/16 of each limit."""
    from pvgcl.io.manifest import MAX_JSON_VALUES, MAX_MANIFEST_BYTES
    rng = np.random.default_rng(0)
    pvg = HierarchicalPVG(2048, 2048)
    for _ in range(1200):
        pts = rng.uniform(0, 2048, (12, 2))
        pvg.add_curve(pts, left=rng.uniform(0, 1, (12, 3)), right=rng.uniform(0, 1, (12, 3)))
    for _ in range(40):
        pvg.add_region(rng.uniform(0, 2048, (30, 2)), laplacian=rng.uniform(-50, 50, 3))
    path = tmp_path / "large.pvg"
    pvgcl.save(pvg, path)
    with zipfile.ZipFile(path) as zf:
        text = zf.read("manifest.json")
    assert len(text) * 16 < MAX_MANIFEST_BYTES and text.count(b",") * 16 < MAX_JSON_VALUES
    loaded = pvgcl.load(path)
    assert np.array_equal(loaded.curves[-1].left, pvg.curves[-1].left)
    assert len(loaded.regions) == 40


# --------------------------------------------- 7. malformed content
def test_duplicate_zip_entries_are_refused(tmp_path):
    path = tmp_path / "dup.pvg"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("manifest.json", json.dumps(manifest_with(width=1)))
        with pytest.warns(UserWarning, match="Duplicate name"):
            zf.writestr("manifest.json", json.dumps(manifest_with()))
    with pytest.raises(PVGFormatError, match="lists the member 'manifest.json' twice"):
        pvgcl.load(path)


@pytest.mark.parametrize("changes, message", [
    (dict(version=True), "unsupported .pvg version True"),
    (dict(version=1.0), "unsupported .pvg version 1.0"),
    (dict(width=True), "width and height must be JSON integers, got True×48"),
    (dict(height=48.0), "width and height must be JSON integers, got 64×48.0"),
    (dict(curves=[curve_entry([[0, 0], [1e30, 1]])]), "points must lie within"),
    (dict(regions=[region_entry([[0, 0], [1e308, 0], [0, 5]])]), "polygon must lie within"),
    (dict(regions=[region_entry([[0, 0], [9, 0], [0, 5]], laplacian=(1e30, 0, 0))]),
     "laplacian must lie within"),
    (dict(regions=[dict(region_entry([[0, 0], [9, 0], [0, 5]]), opacity=True)]), "opacity must be"),
])
def test_malformed_content_is_refused(tmp_path, changes, message):
    path = write_pvg(tmp_path / "bad.pvg", manifest_with(**changes))
    with pytest.raises(PVGFormatError, match=message):
        pvgcl.load(path)


def test_huge_field_coefficient_is_refused(tmp_path):
    pvg = HierarchicalPVG(32, 24)
    pvg.set_field("fine", np.zeros((24, 32, 3)))
    path = tmp_path / "f.pvg"
    pvgcl.save(pvg, path)
    with zipfile.ZipFile(path) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        members = [(n, zf.read(n)) for n in zf.namelist() if n != "manifest.json"]
    manifest["fields"]["fine"]["coefficient"] = 1e300
    write_pvg(path, manifest, members)
    with pytest.raises(PVGFormatError, match=re.escape("coefficient must be in [-1e+06, 1e+06]")):
        pvgcl.load(path)


# ------------------------------------------- property: mutated manifests
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

_JSON_LEAVES = st.one_of(
    st.none(), st.booleans(), st.text(max_size=8),
    st.integers(min_value=-10 ** 30, max_value=10 ** 30),
    st.sampled_from([0, 1, 2, -1, 1e30, -1e308, 1e308, 0.5, 5e-324, 10 ** 400]),
    st.floats(allow_nan=False, allow_infinity=False))
_JSON = st.recursive(_JSON_LEAVES, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)


def _valid_container():
    pvg = HierarchicalPVG(12, 10)
    pvg.add_curve([(1, 1), (10, 8), (4, 9)], left=(1, 0, 0), right=[(0, 0, 1)] * 3, label="hair")
    pvg.add_region([(2, 2), (9, 2), (9, 8)], laplacian=(3, 2, 1), label="skin",
                   origin={"polygon": [(2, 2), (9, 2), (9, 8)], "laplacian": (3, 2, 1)})
    pvg.set_field("residual", np.full((10, 12, 3), 0.01), boundary=np.zeros((10, 12, 3)))
    pvg.metadata = {"vectorizer": {"eps": 0.1}}
    buffer = io.BytesIO()
    from pvgcl.io.pvgfile import write_zip
    from pvgcl.io.pvgfile import manifest_of
    arrays = {}
    manifest = manifest_of(pvg, arrays)
    write_zip(buffer, json.dumps(manifest), arrays)
    with zipfile.ZipFile(io.BytesIO(buffer.getvalue())) as zf:
        members = [(n, zf.read(n)) for n in zf.namelist() if n != "manifest.json"]
    return manifest, members


_VALID = _valid_container()


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, child in value.items():
            yield from _paths(child, prefix + (key,))
    elif isinstance(value, list):
        for i, child in enumerate(value):
            yield from _paths(child, prefix + (i,))


def _mutate(manifest, path, action, value):
    import copy
    manifest = copy.deepcopy(manifest)
    if not path:
        return value if action == "replace" else manifest
    parent = manifest
    for key in path[:-1]:
        parent = parent[key]
    if action == "replace":
        parent[path[-1]] = value
    elif action == "delete":
        del parent[path[-1]]
    elif action == "wrap":
        parent[path[-1]] = [parent[path[-1]]]
    return manifest


@settings(max_examples=int(os.environ.get("PVGCL_FUZZ_EXAMPLES", 80)), deadline=None,
          derandomize="PVGCL_FUZZ_EXAMPLES" not in os.environ,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_load_of_mutated_manifests_fails_only_with_a_format_error(tmp_path_factory, data):
    manifest, members = _VALID
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        paths = list(_paths(manifest))
        path = data.draw(st.sampled_from(paths), label="path")
        action = data.draw(st.sampled_from(["replace", "delete", "wrap"]), label="action")
        manifest = _mutate(manifest, path, action, data.draw(_JSON, label="value"))
    folder = tmp_path_factory.mktemp("fuzz")
    raw = json.dumps(manifest, allow_nan=True).encode() if isinstance(manifest, (dict, list)) \
        else json.dumps(manifest).encode()
    path = write_pvg(folder / "m.pvg", None, members, raw_manifest=raw)
    start = time.perf_counter()
    with peak_memory() as m:
        try:
            pvgcl.load(path)
        except PVGFormatError:
            pass
    assert time.perf_counter() - start < 1.0
    assert m.peak < 1024 * MiB
