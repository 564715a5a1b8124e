"""Hostile inputs (issue 13): each generated here, each bounded in time and memory.

Every case must end in a clear one-line error (``InputError``,
``PVGFormatError``, ``DeviceError``; the CLI's ``pvgcl: error: …`` and exit 2)
or a correct result: no crash, no big allocation, no overwritten input, no
leaked temporary.  Where memory is the point, the peak is measured
(``tracemalloc`` for NumPy and Python allocations).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pvgcl
from pvgcl import HierarchicalPVG, InputError
from pvgcl.cli import main
from pvgcl.errors import DeviceError
from hostile_cases import MiB, one_line_error, peak_memory, write_pvg


# --------------------------------------------------------- 2. FLIP's ppd
@pytest.mark.parametrize("ppd", [1e6, 3e5, 1e9, 1.0, 1001.0])
def test_flip_ppd_out_of_range_is_refused_up_front(ppd):
    a = np.zeros((16, 16, 3), np.float32)
    with pytest.raises(InputError, match="ppd must be between 2 and 1000 pixels per degree"):
        pvgcl.metrics.flip(a, a, ppd=ppd)


def test_cli_metric_ppd_is_checked_before_reading(tmp_path, capsys):
    code = main(["metric", str(tmp_path / "missing.png"), str(tmp_path / "missing.png"),
                 "--ppd", "1e6"])
    assert "ppd must be between 2 and 1000" in one_line_error(capsys, code)


# ------------------------------------------------ 4. memory estimates
def test_render_of_a_huge_empty_pvg_is_refused_with_the_estimate(tmp_path, capsys):
    path = tmp_path / "huge.pvg"
    pvgcl.save(HierarchicalPVG(8192, 8192), path)
    assert path.stat().st_size < 2048
    with peak_memory() as m:
        code = main(["render", str(path), "-o", str(tmp_path / "out.png")])
    line = one_line_error(capsys, code)
    assert "rendering 8192×8192 needs about 20.2 GiB of memory, more than the limit of 2.0 GiB" in line
    assert "PVGCL_MAX_MEMORY" in line
    assert m.peak < 50 * MiB and not (tmp_path / "out.png").exists()


def test_the_memory_limit_is_overridable(monkeypatch):
    pvg = HierarchicalPVG(64, 64)
    pvg.add_curve([(5, 5), (60, 40)], left=(1, 0, 0), right=(0, 0, 1))
    monkeypatch.setenv("PVGCL_MAX_MEMORY", "100M")
    with pytest.raises(InputError, match="rendering 64×64 needs about 257 MiB of memory, more "
                                         "than the limit of 100 MiB"):
        pvgcl.render(pvg)
    monkeypatch.setenv("PVGCL_MAX_MEMORY", "1G")
    assert pvgcl.render(pvg).shape == (64, 64, 3)
    monkeypatch.setenv("PVGCL_MAX_MEMORY", "lots")
    with pytest.raises(InputError, match="PVGCL_MAX_MEMORY='lots' is not a positive size"):
        pvgcl.render(pvg)


@pytest.mark.parametrize("region", [dict(polygon=[(0, 0), (1e6, 0), (0, 1e6)]),
                                    dict(polygon=[(10, 10), (200, 10), (10, 200)], feather=1e6)])
def test_a_soft_light_far_larger_than_the_image_is_refused_before_allocating(region):
    pvg = HierarchicalPVG(256, 256)
    pvg.add_curve([(5, 5), (250, 250)], left=(1, 0, 0), right=(0, 0, 1))
    pvg.add_region(kind="highlight", **region)
    with peak_memory() as m, pytest.raises(InputError, match="a soft light of feather .* needs "
                                                           "about .* GiB of memory"):
        pvgcl.rasterize(pvg)
    assert m.peak < 50 * MiB


def test_render_at_a_large_scale_is_refused():
    pvg = HierarchicalPVG(512, 512)
    with pytest.raises(InputError, match="rendering 8192×8192 needs about"):
        pvgcl.render(pvg, scale=16)
    with pytest.raises(InputError, match="would be 16384×16384, over the size limit"):
        pvgcl.render(pvg, scale=32)


def test_vectorizing_a_huge_image_is_refused_from_its_header(tmp_path):
    from PIL import Image
    path = tmp_path / "black.png"
    Image.new("1", (8192, 8192)).save(path)        # a small file of 64 Mi pixels
    with peak_memory() as m, pytest.raises(InputError, match="vectorizing 8192×8192 needs about"):
        pvgcl.vectorize(str(path))
    assert m.peak < 50 * MiB


# ------------------------------------------------- 5. types and ranges
def _nested(depth):
    value = []
    for _ in range(depth):
        value = [value]
    return value


@pytest.mark.parametrize("call, message", [
    (lambda p: p.curves[0].translate("a", 0), "dx must be a finite number, got str 'a'"),
    (lambda p: p.curves[0].translate(1e308, 1e308), None),
    (lambda p: p.regions[0].scale_laplacian("x"), "factor must be a finite number, got str 'x'"),
    (lambda p: p.regions[0].scale_laplacian(1e308), "laplacian contain NaN or infinite values"),
    (lambda p: p.regions[0].scale_laplacian(1e200), "laplacian must lie within ±1.07374e+09"),
    (lambda p: p.regions[0].translate(None, 1), "dx must be a finite number, got NoneType"),
    (lambda p: pvgcl.Renderer(None), "Renderer needs a HierarchicalPVG, got NoneType"),
    (lambda p: pvgcl.render(p, scale=1e308), "over 16384 px a side"),
    (lambda p: pvgcl.render(p, scale=float("inf")), "scale must be a positive number, got inf"),
    (lambda p: pvgcl.render(p, scale="2"), "scale must be a positive number, got str"),
    (lambda p: HierarchicalPVG(float("inf"), 5), "width and height must be integers"),
    (lambda p: HierarchicalPVG(10 ** 400, 5), "×5 exceeds the limit (16384 px a side"),
    (lambda p: HierarchicalPVG(True, 5), "width and height must be integers"),
    (lambda p: p.add_region([(0, 0), (5, 0), (0, 5)], laplacian=1e300), "laplacian must lie within"),
    (lambda p: p.set_field("fine", np.full((48, 64, 3), 1e30)), "must lie within"),
    (lambda p: setattr(p.fields["fine"], "coefficient", 1e300), "coefficient must be in [-1e+06, 1e+06], got 1e+300"),
    (lambda p: p.add_curve([(0, 0), (10 ** 400, 1)], (0, 0, 0), (1, 1, 1)), "too large"),
    (lambda p: p.add_region([(0, 0), (5, 0), (0, 5)], 1, holes=5), "holes must be a list"),
    (lambda p: pvgcl.rasterize(None), "rasterize() needs a HierarchicalPVG, got NoneType"),
    (lambda p: pvgcl.save(p, None), "the output must be a file name, got NoneType"),
    (lambda p: pvgcl.load(5), "load() path must be a file name, got int"),
    (lambda p: pvgcl.export_svg(p, "x.svg", background="x"), "background must be an H×W×3 array, got str"),
    (lambda p: pvgcl.Renderer(p, tol="x"), "tol must be a number in (0, 1], got str"),
    (lambda p: pvgcl.Renderer(p, max_iter=10 ** 30), "max_iter must be an integer in [1, 10000]"),
    (lambda p: (setattr(p, "metadata", {"a": _nested(5000)}), pvgcl.save(p, "never.pvg")),
     "metadata nests too deeply"),
])
def test_api_misuse_gives_clear_errors(call, message):
    """Each call raises InputError with the message (no TypeError, OverflowError, …)."""
    pvg = HierarchicalPVG(64, 48)
    pvg.add_curve([(5, 5), (60, 40)], left=(1, 0, 0), right=(0, 0, 1))
    pvg.add_region([(10, 10), (30, 10), (30, 30)], laplacian=(2, 2, 2), profile="mesa")
    pvg.set_field("fine", np.zeros((48, 64, 3)))
    with pytest.raises(InputError) as info:
        call(pvg)
    if message is not None:
        assert message in str(info.value)


def test_cli_turns_any_library_failure_into_one_line(monkeypatch, tmp_path, capsys):
    import pvgcl.cli as cli

    def explode(args):
        raise MemoryError("Unable to allocate 29.1 TiB")
    path = tmp_path / "a.pvg"
    pvgcl.save(HierarchicalPVG(32, 32), path)
    monkeypatch.setattr(cli, "cmd_info", explode)
    line = one_line_error(capsys, cli.main(["info", str(path)]))
    assert line.startswith("pvgcl: error: out of memory (Unable to allocate 29.1 TiB)")

    def recurse(args):
        raise RecursionError("maximum recursion depth exceeded")
    monkeypatch.setattr(cli, "cmd_info", recurse)
    assert "nested too deeply" in one_line_error(capsys, cli.main(["info", str(path)]))


@pytest.mark.parametrize("width", [b"Infinity", b"1e400", b"1" + b"0" * 309, b"1" * 4301,
                                   b"true", b"64.5", b'"64"'])
def test_cli_on_hostile_sizes_exits_2_with_one_line(tmp_path, capsys, width):
    text = b'{"format": "pvgcl.pvg", "version": 1, "width": ' + width + b', "height": 8}'
    path = write_pvg(tmp_path / "w.pvg", None, raw_manifest=text)
    one_line_error(capsys, main(["info", str(path)]))


# ---------------------------------------------- 6. outputs that are inputs
def test_svg_and_render_refuse_to_overwrite_their_input(tmp_path, capsys):
    path = tmp_path / "in.pvg"
    pvgcl.save(HierarchicalPVG(32, 32), path)
    before = path.read_bytes()
    for command in (["svg", str(path), "-o", str(path)],
                    ["render", str(path), "-o", str(path)],
                    ["svg", str(path), "-o", str(tmp_path / "." / "in.pvg")]):
        assert "is also an input" in one_line_error(capsys, main(command))
    os.symlink(path, tmp_path / "link.svg")
    assert "is also an input" in one_line_error(
        capsys, main(["svg", str(path), "-o", str(tmp_path / "link.svg")]))
    assert path.read_bytes() == before


def test_metric_map_refuses_to_overwrite_the_reference(tmp_path, capsys):
    from pvgcl.io.images import write_image
    ref = tmp_path / "ref.png"
    write_image(ref, np.full((16, 16, 3), 0.5, np.float32))
    before = ref.read_bytes()
    code = main(["metric", str(ref), str(ref), "--map", str(ref)])
    assert "--map" in one_line_error(capsys, code) and ref.read_bytes() == before


def test_previews_never_replace_a_users_file(tmp_path, capsys):
    from pvgcl.io.images import write_image
    from pvgcl.vectorization.preview import check_preview_folder
    folder = tmp_path / "prev"
    folder.mkdir()
    photo = folder / "dc.png"
    write_image(photo, np.full((32, 32, 3), 0.25, np.float32))
    before = photo.read_bytes()
    out = tmp_path / "out.pvg"
    code = main(["vectorize", str(photo), "-o", str(out), "--preview", str(folder)])
    assert "preview panel" in one_line_error(capsys, code)
    other = folder / "original.png"
    other.write_bytes(b"mine")
    with pytest.raises(InputError, match="already holds original.png, which pvgcl did not write"):
        check_preview_folder(folder, [])
    assert photo.read_bytes() == before and not out.exists()


# ------------------------------------------------ 8. device strings
@pytest.mark.parametrize("spec", ["a:b", ":", "0:0:0", "-1:-1", "0:", ":0", "-1"])
def test_device_strings_that_do_not_parse_are_errors(spec):
    from pvgcl.device import get_context
    with pytest.raises(DeviceError, match="is not 'P:D'"):
        get_context(spec)


def test_device_index_that_does_not_exist_is_an_error():
    from pvgcl.device import get_context
    with pytest.raises(DeviceError, match="no OpenCL device 99:0"):
        get_context("99:0")
    assert get_context("0:0") is get_context("0")


# ------------------------------------------------ 9. stale temporaries
_SLOW_WRITER = """
import sys, time
from pvgcl.io.atomic import atomic_write
def write(handle):
    handle.write(b"x" * 100000)
    handle.flush()
    print("writing", flush=True)
    time.sleep(60)
atomic_write(sys.argv[1], write)
"""


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    target = tmp_path / "out.pvg"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(target)],
                            stdout=subprocess.PIPE, env=env)
    try:
        assert proc.stdout.readline().strip() == b"writing"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
        proc.stdout.close()
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert len(leftovers) == 1 and leftovers[0].startswith(f".out.pvg.{proc.pid}.")
    pvgcl.save(HierarchicalPVG(16, 16), target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.pvg"]


_CONCURRENT_WRITER = """
import sys
import numpy as np
import pvgcl
pvg = pvgcl.HierarchicalPVG(64, 48)
pvg.set_field("fine", np.full((48, 64, 3), float(sys.argv[2])))
for _ in range(10):
    pvgcl.save(pvg, sys.argv[1])
"""


def test_concurrent_writers_of_one_file_leave_one_whole_file(tmp_path):
    target = tmp_path / "out.pvg"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    writers = [subprocess.Popen([sys.executable, "-c", _CONCURRENT_WRITER, str(target),
                                 str(0.01 * (i + 1))], env=env, stderr=subprocess.PIPE)
               for i in range(3)]
    errors = [w.communicate(timeout=120)[1] for w in writers]
    assert all(w.returncode == 0 for w in writers), errors
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.pvg"]
    value = float(pvgcl.load(target).fields["fine"].laplacian[0, 0, 0])
    assert any(abs(value - 0.01 * (i + 1)) < 1e-3 for i in range(3))


def test_a_live_writers_temporary_is_kept(tmp_path):
    from pvgcl.io.atomic import remove_stale_temporaries
    live = tmp_path / f".out.pvg.{os.getpid()}.abc123.tmp"
    old_unknown = tmp_path / ".out.pvg.zz9.tmp"
    other = tmp_path / ".other.pvg.1.abc.tmp"
    for p in (live, old_unknown, other):
        p.write_bytes(b"x")
    os.utime(old_unknown, (time.time() - 3600, time.time() - 3600))
    removed = remove_stale_temporaries(tmp_path / "out.pvg")
    assert removed == [old_unknown] and live.exists() and other.exists()


# ------------------------------------------------ 10. messages
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int32])
def test_float_and_int32_tiffs_are_read(tmp_path, dtype):
    import cv2
    from pvgcl.io.images import read_image
    rgb = np.random.default_rng(1).uniform(0, 1, (20, 24, 3))
    data = rgb if dtype != np.int32 else np.rint(rgb * 65535)
    path = tmp_path / "x.tif"
    assert cv2.imwrite(str(path), data.astype(dtype)[:, :, ::-1])
    expected = rgb if dtype != np.int32 else np.rint(rgb * 65535) / 65535
    assert np.abs(read_image(path) - expected).max() < 1e-6


def test_int32_tiff_outside_16_bits_names_the_dtype(tmp_path):
    import cv2
    from pvgcl.io.images import read_image
    path = tmp_path / "x.tif"
    cv2.imwrite(str(path), np.full((20, 20, 3), 1 << 20, np.int32))
    with pytest.raises(InputError, match="holds int32 samples outside the 16-bit range"):
        read_image(path)


def test_edge_model_directory_is_named_a_directory(tmp_path, capsys):
    code = main(["vectorize", str(tmp_path / "in.png"), "-o", str(tmp_path / "o.pvg"),
                 "--edge-model", str(tmp_path)])
    assert "is a directory, not a file" in one_line_error(capsys, code)


def test_bad_preview_folder_is_refused_before_any_work(tmp_path, capsys):
    from pvgcl.io.images import write_image
    src = tmp_path / "in.png"
    write_image(src, np.full((32, 32, 3), 0.5, np.float32))
    (tmp_path / "file").write_bytes(b"")
    for preview, message in ((tmp_path / "file", "is a file, not a folder"),
                             (tmp_path / "no" / "such", "does not exist")):
        code = main(["vectorize", str(src), "-o", str(tmp_path / "o.pvg"),
                     "--preview", str(preview)])
        assert message in one_line_error(capsys, code)
        assert not (tmp_path / "o.pvg").exists()


def test_vectorize_reads_a_float_tiff(tmp_path):
    import cv2
    from pvgcl.io.images import image_shape
    path = tmp_path / "x.tif"
    cv2.imwrite(str(path), np.random.default_rng(2).uniform(0, 1, (40, 56, 3)).astype(np.float32))
    assert image_shape(path) == (40, 56)
    assert pvgcl.vectorize(str(path)).shape == (40, 56)
