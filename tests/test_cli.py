import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import pvgcl
from pvgcl.cli import main
from pvgcl.io.images import read_image
from pvgcl.solver.synthetic import synthetic_pvg


@pytest.fixture()
def pvg_file(tmp_path):
    path = tmp_path / "s.pvg"
    pvgcl.save(synthetic_pvg(96, 64, seed=2), path)
    return path


def one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pvgcl: error: ")
    return err[0]


def test_render_writes_the_levels_and_scale(tmp_path, pvg_file):
    out = tmp_path / "r.png"
    assert main(["render", str(pvg_file), "-o", str(out), "--levels", "base", "--scale", "2"]) == 0
    img = read_image(out)
    assert img.shape == (128, 192, 3)
    expect = pvgcl.render(pvgcl.load(pvg_file), levels="base", scale=2)
    assert np.abs(img - expect).max() <= 0.5 / 255 + 1e-6  # 8-bit PNG rounding


def test_info_reports_counts_and_dc_ratio(pvg_file, capsys):
    assert main(["info", str(pvg_file)]) == 0
    text = capsys.readouterr().out
    pvg = pvgcl.load(pvg_file)
    mask = pvgcl.rasterize(pvg).mask
    assert "size:      96×64" in text
    assert f"{len(pvg.curves)} diffusion curves" in text
    assert f"{100 * mask.mean():.2f}% of the image" in text
    assert f"{pvg.counts()['hpr']} highlight regions" in text


def test_svg_command(tmp_path, pvg_file):
    out = tmp_path / "s.svg"
    assert main(["svg", str(pvg_file), "-o", str(out), "--background", "base"]) == 0
    root = ET.parse(out).getroot()
    assert root.tag.endswith("svg") and root.find("{http://www.w3.org/2000/svg}image") is not None


def test_errors_are_one_line_and_nothing_is_written(tmp_path, capsys):
    bad = tmp_path / "bad.pvg"
    bad.write_bytes(b"not a zip at all")
    out = tmp_path / "r.png"
    assert main(["render", str(bad), "-o", str(out)]) == 2
    assert "is not a readable .pvg file" in one_error_line(capsys)
    assert not out.exists()
    assert main(["info", str(tmp_path / "missing.pvg")]) == 2
    assert "no such file" in one_error_line(capsys)


def test_bad_levels_and_scale(tmp_path, pvg_file, capsys):
    assert main(["render", str(pvg_file), "-o", str(tmp_path / "x.png"), "--levels", "skin"]) == 2
    assert "unknown level 'skin'" in one_error_line(capsys)
    assert main(["render", str(pvg_file), "-o", str(tmp_path / "x.png"), "--scale", "-1"]) == 2
    assert "scale must be a positive number" in one_error_line(capsys)


def test_devices_lists_the_default(capsys):
    assert main(["devices"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("* 0:0 ") or any(line.startswith("* ") for line in lines)


def test_python_dash_m_entry_point(pvg_file):
    proc = subprocess.run([sys.executable, "-m", "pvgcl", "info", str(pvg_file)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "diffusion curves" in proc.stdout


def _commands(parser):
    import argparse
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(action.choices)


def test_a_command_line_builds_the_parsers_of_its_own_command_only():
    """Each module registers exactly the commands SUBCOMMAND_MODULES names
    for it, so `pvgcl NAME` finds NAME with only that module imported."""
    from pvgcl.cli import SUBCOMMAND_MODULES, build_parser
    everything = _commands(build_parser())
    external = {name for names, _, _ in SUBCOMMAND_MODULES for name in names}
    built_in = everything - external
    assert {"devices", "render", "info", "svg", "demo"} <= built_in
    for names, _, _ in SUBCOMMAND_MODULES:
        for name in names:
            assert _commands(build_parser(name)) == built_in | set(names)


def test_batch_command_line_does_not_load_opencl_before_its_workers():
    probe = ("import sys; from pvgcl.cli import _command, build_parser; "
             "build_parser(_command(['batch', 'in', '-o', 'out'])); "
             "print('pyopencl' in sys.modules, 'pvgcl.edit' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
