"""pvgcl light / retouch: the same edits as the Python API, and one-line errors."""
import numpy as np
import pytest

import pvgcl
from pvgcl.cli import main

from test_cli import one_error_line


@pytest.fixture
def lit_file(tmp_path):
    """A 96² PVG: two curves, a highlight on the skin, a shadow on the nose, a fine field."""
    pvg = pvgcl.HierarchicalPVG(width=96, height=96)
    pvg.add_curve([(5, 10), (90, 12)], left=(0.9, 0.7, 0.6), right=(0.8, 0.6, 0.5))
    pvg.add_curve([(5, 85), (90, 84)], left=(0.7, 0.5, 0.4), right=(0.6, 0.45, 0.35))
    t = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    pvg.add_region(np.c_[30 + 8 * np.cos(t), 40 + 6 * np.sin(t)], kind="highlight", label="skin",
                   amplitude=(0.1, 0.09, 0.08), feather=4)
    pvg.add_region(np.c_[65 + 7 * np.cos(t), 55 + 7 * np.sin(t)], kind="shadow", label="nose",
                   amplitude=(-0.06, -0.04, -0.03), feather=3)
    rng = np.random.default_rng(0)
    pvg.set_field("fine", rng.normal(0, 0.01, (96, 96, 3)))
    path = tmp_path / "lit.pvg"
    pvgcl.save(pvg, path)
    return path


def test_list_prints_every_light(lit_file, capsys):
    assert main(["light", str(lit_file), "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[:3] for line in lines] == [["0", "highlight", "skin"],
                                                    ["1", "shadow", "nose"]]
    assert "at    30.0    40.0" in lines[0] and "feather    4.0 px" in lines[0]


def test_scale_by_kind_renders_what_the_api_renders(tmp_path, lit_file):
    out, png = tmp_path / "out.pvg", tmp_path / "out.png"
    assert main(["light", str(lit_file), "-o", str(out), "--kind", "highlight", "--scale", "0",
                 "--render", str(png)]) == 0
    expect = pvgcl.load(lit_file)
    expect.regions_by(kind="highlight")[0].scale_laplacian(0)
    got = pvgcl.load(out)
    assert np.array_equal(got.regions[0].amplitude, np.zeros(3))
    assert np.array_equal(got.regions[1].amplitude, expect.regions[1].amplitude)
    assert np.allclose(pvgcl.read_image(png), np.clip(pvgcl.render(expect), 0, 1), atol=1 / 255)


def test_move_picks_the_lights_at_a_point(tmp_path, lit_file):
    out = tmp_path / "out.pvg"
    assert main(["light", str(lit_file), "-o", str(out), "--at", "65,55", "--move=-10,4"]) == 0
    before, after = pvgcl.load(lit_file), pvgcl.load(out)
    assert np.allclose(after.regions[1].polygon, before.regions[1].polygon + (-10, 4))
    assert np.array_equal(after.regions[0].polygon, before.regions[0].polygon)


def test_add_paints_a_soft_highlight_and_a_proportional_shadow(tmp_path, lit_file):
    out = tmp_path / "out.pvg"
    assert main(["light", str(lit_file), "-o", str(out), "--add", "48,30,10,6"]) == 0
    new = pvgcl.load(out).regions[-1]
    assert new.kind == "highlight" and new.profile == "soft"
    assert np.allclose(new.amplitude, 0.08) and np.allclose(new.polygon.mean(axis=0), (48, 30))
    # a shadow takes a share of the colour beneath, channel by channel
    assert main(["light", str(lit_file), "-o", str(out), "--add", "20,70,6,6", "--kind", "shadow",
                 "--peak", "0.3", "--feather", "3"]) == 0
    shade = pvgcl.load(out).regions[-1]
    beneath = pvgcl.render(pvgcl.load(lit_file))[67:74, 17:24].reshape(-1, 3).mean(axis=0)
    assert shade.kind == "shadow" and shade.feather == 3
    assert np.allclose(shade.amplitude, -0.3 * beneath, atol=1e-6)


def test_retouch_sets_the_fine_coefficient(tmp_path, lit_file):
    out = tmp_path / "out.pvg"
    assert main(["retouch", str(lit_file), "0", "-o", str(out)]) == 0
    assert pvgcl.load(out).fields["fine"].coefficient == 0
    assert np.allclose(pvgcl.render(pvgcl.load(out)),
                       pvgcl.render(pvgcl.load(lit_file), levels="dc+hpr+spr"), atol=1e-5)


@pytest.mark.parametrize("argv, message", [
    (["--scale", "2"], "give -o OUT.pvg for the edited PVG (or --list to see the lights)"),
    (["-o", "{out}"], "nothing to do: give --scale K, --move DX,DY or --add X,Y,RX,RY"),
    (["-o", "{out}", "--at", "2,2", "--scale", "0"],
     "no light matches --at 2,2 (see pvgcl light IN --list)"),
    (["-o", "{out}", "--kind", "shadow", "--part", "skin", "--scale", "0"],
     "no light matches --kind shadow, --part skin (see pvgcl light IN --list)"),
    (["-o", "{out}", "--index", "5", "--scale", "0"],
     "--index 5: the PVG has 2 lights (numbers 0–1; see --list)"),
    (["-o", "{out}", "--index", "a", "--scale", "0"],
     "--index takes light numbers from --list, e.g. 0,3, got 'a'"),
    (["-o", "{out}", "--move", "3"], "--move takes DX,DY (pixels), got '3'"),
    (["-o", "{out}", "--add", "1,2,3"], "--add takes X,Y,RX,RY (pixels), got '1,2,3'"),
    (["-o", "{out}", "--add", "10,10,0,5"], "--add: the semi-axes RX, RY must be > 0, got 0, 5"),
    (["-o", "{out}", "--add", "10,10,5,5", "--scale", "2"],
     "--add paints a new light; --scale and --move edit existing ones: run them one at a time"),
    (["-o", "{out}", "--add", "10,10,5,5", "--kind", "shadow", "--peak", "2"],
     "--peak of a shadow is the share of the colour it takes away at its centre, in (0, 1]; got 2"),
    (["-o", "{out}", "--scale", "2", "--peak", "0.1"], "--peak and --feather go with --add"),
])
def test_bad_light_edits_are_one_line(tmp_path, lit_file, capsys, argv, message):
    out = tmp_path / "x.pvg"
    argv = [a.replace("{out}", str(out)) for a in argv]
    assert main(["light", str(lit_file)] + argv) == 2
    assert one_error_line(capsys) == f"pvgcl: error: {message}"
    assert not out.exists()


def test_retouch_needs_a_fine_field(tmp_path, capsys):
    pvg = pvgcl.HierarchicalPVG(width=32, height=32)
    pvg.add_curve([(2, 2), (30, 30)], left=(1, 0, 0), right=(0, 0, 1))
    path = tmp_path / "bare.pvg"
    pvgcl.save(pvg, path)
    assert main(["retouch", str(path), "0", "-o", str(tmp_path / "x.pvg")]) == 2
    assert one_error_line(capsys) == f"pvgcl: error: {str(path)!r} has no fine-detail field to retouch"
