"""pvgcl deform / smile / landmarks."""
import numpy as np
import pytest

import pvgcl
from pvgcl.cli import main
from pvgcl.edit import deform

from test_cli import one_error_line
from test_landmarks import ellipse, face  # noqa: F401  (fixture)


@pytest.fixture
def face_file(tmp_path, face):
    path = tmp_path / "face.pvg"
    pvgcl.save(face, path)
    return path


def test_deform_writes_the_same_pvg_as_the_api(tmp_path, face_file):
    out, png = tmp_path / "out.pvg", tmp_path / "out.png"
    assert main(["deform", str(face_file), "--move", "44,92:44,88", "--move", "84,92:84,88",
                 "-o", str(out), "--render", str(png)]) == 0
    expect = deform(pvgcl.load(face_file), [(44, 92), (84, 92)], [(44, 88), (84, 88)])
    got = pvgcl.load(out)
    assert all(np.allclose(a.points, b.points) for a, b in zip(got.curves, expect.curves))
    assert pvgcl.read_image(png).shape == (128, 128, 3)


def test_smile_and_landmarks(tmp_path, face_file, capsys):
    out = tmp_path / "smile.pvg"
    assert main(["smile", str(face_file), "0.5", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["landmarks", str(out)]) == 0
    lines = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()}
    assert float(lines["mouth_left"][2]) < 92 - 2 and lines["mouth_left"][3] == "(curves)"


def test_bad_moves_and_folds_are_one_line(tmp_path, face_file, capsys):
    out = str(tmp_path / "x.pvg")
    assert main(["deform", str(face_file), "--move", "1,2,3", "-o", out]) == 2
    assert one_error_line(capsys) == "pvgcl: error: --move takes x0,y0:x1,y1 (pixels), got '1,2,3'"
    assert main(["deform", str(face_file), "--move", "500,2:3,4", "-o", out]) == 2
    assert one_error_line(capsys) == ("pvgcl: error: source_points[0] = (500, 2) lies outside "
                                      "the 128×128 image")
    assert main(["deform", str(face_file), "--move", "60,60:70,60", "--move", "64,60:54,60",
                 "-o", out]) == 2
    assert "the displacement folds near" in one_error_line(capsys)
