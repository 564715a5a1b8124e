"""The shipped examples run and their edits look like what they say."""
import runpy
import sys
from pathlib import Path

import numpy as np

from pvgcl.io.images import read_image

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_edit_portrait_runs_and_its_light_edit_is_soft_light(tmp_path, monkeypatch):
    """The light edit (highlights ×2, shadows ×0.5, a new soft highlight) moves
    no pixel by more than a strong real light would: the old recipe (a mesa of
    P = 20 at 40 % opacity) painted a white blob, 0.53 at the 99.9th percentile."""
    monkeypatch.setattr(sys, "argv", ["edit_portrait.py", "-o", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / "edit_portrait.py"), run_name="__main__")
    for name in ("all_levels", "retouch_fine_off", "light_edit", "hair_auburn", "smile",
                 "all_levels_x2"):
        assert (tmp_path / f"{name}.png").is_file(), name
    assert (tmp_path / "edited.pvg").is_file() and (tmp_path / "edited.svg").is_file()
    before = read_image(tmp_path / "all_levels.png")
    change = np.abs(read_image(tmp_path / "light_edit.png") - before).max(axis=2)
    assert 0.0005 < change.mean() < 0.005                # visible, not a repaint
    assert np.quantile(change, 0.999) < 0.2
