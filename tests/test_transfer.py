"""Semantic colour transfer and recolouring of curve colours (pvgcl.edit)."""
import warnings

import numpy as np
import pytest

from pvgcl import HierarchicalPVG
from pvgcl.edit import parse_color, recolor, transfer_colors
from pvgcl.edit.transfer import rgb_to_lab, vertex_weights
from pvgcl.errors import InputError

SIZE = 64


def _portrait(skin, hair, seed=0, border=((0.8, 0.6, 0.5), (0.2, 0.1, 0.05))):
    """A PVG with skin-only and hair-only curves of the given colour sets,
    a skin|hair border curve, a background curve and a top-level field."""
    rng = np.random.default_rng(seed)
    pvg = HierarchicalPVG(SIZE, SIZE)
    for i, colour in enumerate(skin):
        y = 4 + 2 * i
        pvg.add_curve([(5, y), (20, y + 0.5), (30, y)], left=colour, right=colour, label="skin",
                      side_labels=("skin", "skin"))
    for i, colour in enumerate(hair):
        y = 4 + 2 * i
        pvg.add_curve([(35, y), (45, y), (58, y + 1)], left=colour, right=colour, label="hair",
                      side_labels=("hair", "hair"))
    pvg.add_curve([(5, 50), (58, 50)], left=border[0], right=border[1], label="hair",
                  side_labels=("skin", "hair"))
    pvg.add_curve([(5, 60), (58, 60)], left=(0.9, 0.9, 0.95), right=(0.9, 0.9, 0.95),
                  label="background")
    pvg.add_region([(10, 10), (30, 10), (30, 30), (10, 30)], laplacian=(5, 5, 5))
    pvg.set_field("residual", rng.normal(0, 0.01, (SIZE, SIZE, 3)),
                  boundary=rng.normal(0, 0.01, (SIZE, SIZE, 3)))
    return pvg


def _colours(pvg):
    return [(c.left.copy(), c.right.copy()) for c in pvg.curves]


def _source():
    skin = [(0.85, 0.65, 0.55), (0.75, 0.55, 0.45), (0.65, 0.45, 0.35), (0.9, 0.75, 0.65)]
    hair = [(0.25, 0.15, 0.1), (0.35, 0.2, 0.12), (0.15, 0.1, 0.08)]
    return _portrait(skin, hair)


def _reference():
    skin = [(0.55, 0.38, 0.28), (0.45, 0.3, 0.22), (0.62, 0.45, 0.33)]
    hair = [(0.85, 0.7, 0.4), (0.75, 0.6, 0.3), (0.9, 0.8, 0.55), (0.7, 0.55, 0.35)]
    return _portrait(skin, hair, seed=1, border=((0.5, 0.35, 0.25), (0.8, 0.65, 0.35)))


def _part_samples(pvg, part):
    lab, w = [], []
    for c in pvg.curves:
        for side, colours in zip(c.side_labels, (c.left, c.right)):
            if side == part:
                lab.append(rgb_to_lab(colours))
                w.append(vertex_weights(c.points))
    w = np.concatenate(w)
    return np.concatenate(lab), w / w.sum()


def _w2(a, b):
    import ot
    (xa, wa), (xb, wb) = a, b
    return float(np.sqrt(ot.emd2(wa, wb, ot.dist(xa, xb))))


def test_strength_zero_is_the_identity_and_the_input_is_untouched():
    src, ref = _source(), _reference()
    before = _colours(src)
    same = transfer_colors(src, ref, strength=0.0)
    assert same is not src
    for (l0, r0), c in zip(before, same.curves):
        assert np.array_equal(l0, c.left) and np.array_equal(r0, c.right)
    moved = transfer_colors(src, ref)
    for (l0, r0), c in zip(before, src.curves):         # the input is unchanged
        assert np.array_equal(l0, c.left) and np.array_equal(r0, c.right)
    assert any(not np.allclose(a.left, b.left) for a, b in zip(src.curves, moved.curves))


def test_each_part_moves_to_the_reference_distribution():
    src, ref = _source(), _reference()
    out = transfer_colors(src, ref)
    for part in ("skin", "hair"):
        before = _w2(_part_samples(src, part), _part_samples(ref, part))
        after = _w2(_part_samples(out, part), _part_samples(ref, part))
        assert after < 0.25 * before, (part, before, after)
        lab, w = _part_samples(out, part)
        rlab, rw = _part_samples(ref, part)
        # Barycentric OMT keeps the reference's mean colour (within the map's smoothing).
        assert np.linalg.norm(w @ lab - rw @ rlab) < 0.15 * before


def test_border_curves_move_each_side_by_its_own_part():
    src, ref = _source(), _reference()
    out = transfer_colors(src, ref)
    border_in, border_out = src.curves[-2], out.curves[-2]
    skin_ref = _part_samples(ref, "skin")
    hair_ref = _part_samples(ref, "hair")
    left, right = rgb_to_lab(border_out.left).mean(0), rgb_to_lab(border_out.right).mean(0)
    # The skin side lands among the reference's skin colours, the hair side among its hair.
    assert np.linalg.norm(left - skin_ref[1] @ skin_ref[0]) < np.linalg.norm(left - hair_ref[1] @ hair_ref[0])
    assert np.linalg.norm(right - hair_ref[1] @ hair_ref[0]) < np.linalg.norm(right - skin_ref[1] @ skin_ref[0])
    assert not np.allclose(border_in.left, border_out.left)


def test_only_the_chosen_parts_move_and_middle_top_are_kept():
    src, ref = _source(), _reference()
    out = transfer_colors(src, ref, parts="hair")
    for a, b in zip(src.curves, out.curves):
        for side, x, y in zip(a.side_labels, (a.left, a.right), (b.left, b.right)):
            if side != "hair":
                assert np.array_equal(x, y)
    assert np.array_equal(src.fields["residual"].laplacian, out.fields["residual"].laplacian)
    assert np.array_equal(src.fields["residual"].boundary, out.fields["residual"].boundary)
    assert [r.laplacian.tolist() for r in src.regions] == [r.laplacian.tolist() for r in out.regions]


def test_strength_blends_linearly():
    src, ref = _source(), _reference()
    full, half = transfer_colors(src, ref), transfer_colors(src, ref, strength=0.5)
    for a, f, h in zip(src.curves, full.curves, half.curves):
        np.testing.assert_allclose(h.left, (a.left + f.left) / 2, atol=1e-9)


def test_absent_part_warns_and_is_skipped():
    src, ref = _source(), _reference()
    with pytest.warns(UserWarning) as record:
        out = transfer_colors(src, ref, parts=["hair", "hat"])
    assert [str(w.message) for w in record] == [
        "part 'hat' is absent from the input and the reference; skipped"]
    assert len(out.curves) == len(src.curves)


def test_reference_without_a_face():
    src = _source()
    faceless = HierarchicalPVG(SIZE, SIZE)
    faceless.add_curve([(1, 1), (30, 30)], left=(0, 0, 0), right=(1, 1, 1), label="background")
    with pytest.raises(InputError) as err:
        transfer_colors(src, faceless)
    assert str(err.value) == "the reference has no face: none of its curves borders skin"
    grey = np.full((64, 64, 3), 0.5)
    with pytest.raises(InputError) as err:
        transfer_colors(src, grey)
    assert str(err.value) == "the reference image has no face: no face was found in it"


@pytest.mark.parametrize("bad", [-0.1, 1.5, "x", float("nan")])
def test_bad_strength(bad):
    with pytest.raises(InputError, match="strength must be a number in"):
        transfer_colors(_source(), _reference(), strength=bad)


# -- recolour ------------------------------------------------------------------

def test_parse_color_forms_and_errors():
    np.testing.assert_allclose(parse_color("#6b3a2a"), np.array([0x6b, 0x3a, 0x2a]) / 255)
    np.testing.assert_allclose(parse_color("#fff"), [1, 1, 1])
    np.testing.assert_allclose(parse_color("0.2, 0.4,0.6"), [0.2, 0.4, 0.6])
    np.testing.assert_allclose(parse_color((0, 0.5, 1)), [0, 0.5, 1])
    for bad in ("#6b3a2g", "red", "1,2,3", "#12345", (0.1, 0.2)):
        with pytest.raises(InputError) as err:
            parse_color(bad)
        assert str(err.value) == (f"bad colour {bad!r}: use '#rrggbb', '#rgb' or 'r,g,b' with "
                                  "numbers in [0, 1]")


def _hair_pvg():
    pvg = HierarchicalPVG(SIZE, SIZE)
    ramp = np.linspace(0.14, 0.34, 9)
    left = np.stack([ramp, ramp * 0.7, ramp * 0.5], 1)    # a strand from shadow to highlight
    pts = [(4 + 6 * i, 20 + (i % 2)) for i in range(9)]
    pvg.add_curve(pts, left=left, right=left[::-1], label="hair")
    pvg.add_curve([(4, 40), (60, 40)], left=(0.85, 0.65, 0.55), right=(0.2, 0.12, 0.08),
                  label="hair", side_labels=("skin", "hair"))
    return pvg


def test_recolor_keeps_the_luminance_variation():
    pvg = _hair_pvg()
    target = parse_color("#6b3a2a")
    out = recolor(pvg, "hair", color=target, lightness=False)
    before, after = rgb_to_lab(pvg.curves[0].left), rgb_to_lab(out.curves[0].left)
    np.testing.assert_allclose(after[:, 0], before[:, 0], atol=0.6)   # L kept
    # hue and chroma moved: the strand's mean a, b is the target's, its variation kept
    shift = rgb_to_lab(target)[1:] - before[:, 1:].mean(0)
    np.testing.assert_allclose(after[:, 1:] - before[:, 1:], np.broadcast_to(shift, after[:, 1:].shape), atol=1.5)
    np.testing.assert_array_equal(out.curves[1].left, pvg.curves[1].left)  # the skin side
    lit = recolor(pvg, "hair", color=target)
    L = rgb_to_lab(lit.curves[0].left)[:, 0]
    assert np.all(np.diff(L) > 0)                                   # order of lightness kept
    assert np.ptp(L) > 0.5 * np.ptp(before[:, 0])                   # highlights survive


def test_recolor_leaves_a_mislabelled_side_alone():
    pvg = HierarchicalPVG(SIZE, SIZE)
    for i in range(6):
        pvg.add_curve([(4, 4 + 4 * i), (60, 4 + 4 * i)], left=(0.2, 0.12, 0.08),
                      right=(0.22, 0.13, 0.09), label="hair")
    wall = pvg.add_curve([(4, 50), (60, 50)], left=(0.2, 0.12, 0.08), right=(0.92, 0.92, 0.9),
                         label="hair", side_labels=("hair", "hair"))
    out = recolor(pvg, "hair", color="#2a2a6b")
    np.testing.assert_allclose(out.curves[-1].right, wall.right, atol=1e-3)
    assert not np.allclose(out.curves[-1].left, wall.left)


def test_recolor_errors():
    pvg = _hair_pvg()
    with pytest.raises(InputError, match="exactly one of color= and transform="):
        recolor(pvg, "hair")
    with pytest.raises(InputError) as err:
        recolor(pvg, "lip", color="#ff0000")
    assert str(err.value) == "the PVG has no curves bordering 'lip'"
    with pytest.raises(InputError, match="transform must return finite"):
        recolor(pvg, "hair", transform=lambda lab: lab[:, :2])


def test_recolor_transform_on_chosen_curves():
    pvg = _hair_pvg()

    def lighten(lab):
        out = lab.copy()
        out[:, 0] += 20
        return out

    out = recolor(pvg, "hair", transform=lighten, curves=[0])
    assert rgb_to_lab(out.curves[0].left)[:, 0].mean() > rgb_to_lab(pvg.curves[0].left)[:, 0].mean() + 15
    np.testing.assert_array_equal(out.curves[1].right, pvg.curves[1].right)


# -- command line ----------------------------------------------------------------

def test_cli_transfer_recolor_and_errors(tmp_path, capsys):
    from pvgcl import save
    from pvgcl.cli import main
    src, ref = tmp_path / "in.pvg", tmp_path / "ref.pvg"
    save(_source(), src)
    save(_reference(), ref)
    out = tmp_path / "out.pvg"
    assert main(["transfer", str(src), str(ref), "-o", str(out), "--parts", "hair,hat",
                 "--strength", "0.8"]) == 0
    printed = capsys.readouterr().out
    assert "pvgcl: warning: part 'hat' is absent from the input and the reference; skipped" in printed
    assert out.is_file()
    assert main(["recolor", str(src), "--part", "hair", "--color", "#6b3a2a", "-o", str(out)]) == 0
    assert main(["recolor", str(src), "--part", "hair", "--color", "#zz0000", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("pvgcl: error: bad colour '#zz0000': use '#rrggbb', '#rgb' or 'r,g,b' "
                           "with numbers in [0, 1]")
