import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pvgcl import HierarchicalPVG, InputError
from pvgcl.io.svg import export_svg, to_svg

NS = {"s": "http://www.w3.org/2000/svg"}


def test_svg_shows_both_side_colours_and_regions(tmp_path):
    pvg = HierarchicalPVG(80, 60)
    pvg.add_curve([(5, 30), (40, 10), (75, 30)], left=(1, 0, 0), right=(0, 0, 1), label="lip")
    pvg.add_region([(10, 40), (30, 40), (30, 55)], laplacian=(5, 5, 5), kind="highlight",
                   holes=[[(15, 45), (20, 45), (20, 50)]], profile="mesa")
    pvg.add_region([(50, 40), (70, 40), (70, 55)], amplitude=(-0.1, -0.08, -0.06), feather=3.5,
                   kind="shadow", opacity=0.5)
    path = tmp_path / "a.svg"
    export_svg(pvg, path)
    root = ET.parse(path).getroot()
    assert root.get("viewBox") == "-0.5 -0.5 80 60"
    strokes = {p.get("stroke") for p in root.iterfind(".//s:polyline", NS)}
    assert strokes == {"#ff0000", "#0000ff"}
    group = root.find(".//s:g[@class='curve']", NS)
    assert group.get("data-label") == "lip"
    paths = root.findall(".//s:path", NS)
    assert [p.get("class") for p in paths] == ["region highlight", "region shadow"]
    assert paths[0].get("d").count("M") == 2 and paths[0].get("fill-rule") == "evenodd"
    assert paths[1].get("data-opacity") == "0.5" and paths[1].get("data-blend") == "burn"
    assert paths[0].get("data-profile") == "mesa" and paths[0].get("data-laplacian") == "5,5,5"
    # a soft light: the polygon blurred by its feather, its amplitude recorded
    assert paths[1].get("data-amplitude") == "-0.1,-0.08,-0.06"
    blur = root.find(".//s:filter/s:feGaussianBlur", NS)
    assert blur.get("stdDeviation") == "3.5" and paths[1].get("filter") == "url(#light1)"


def test_colour_gradients_split_into_runs():
    pvg = HierarchicalPVG(100, 10)
    n = 50
    pvg.add_curve(np.c_[np.linspace(2, 98, n), np.full(n, 5)], left=np.linspace(0, 1, n)[:, None].repeat(3, 1),
                  right=(0.5, 0.5, 0.5))
    root = ET.fromstring(to_svg(pvg))
    lines = root.findall(".//s:polyline", NS)
    assert len(lines) > 10  # the left gradient needs many runs, the right one only one


def test_background_must_match():
    pvg = HierarchicalPVG(8, 8)
    with pytest.raises(InputError, match="background must be 8×8×3 like the PVG, got"):
        to_svg(pvg, background=np.zeros((4, 4, 3)))
    assert "data:image/png;base64," in to_svg(pvg, background=np.zeros((8, 8, 3)))
