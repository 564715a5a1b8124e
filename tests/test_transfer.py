"""Semantic colour transfer and recolouring of curve colours (pvgcl.edit)."""
import warnings

import numpy as np
import pytest

from pvgcl import HierarchicalPVG, render
from pvgcl.edit import parse_color, recolor, transfer_colors
from pvgcl.edit.part_pixels import part_map
from pvgcl.edit.transfer import rgb_to_lab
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


def _source_sets():
    skin = [(0.85, 0.65, 0.55), (0.75, 0.55, 0.45), (0.65, 0.45, 0.35), (0.9, 0.75, 0.65)]
    hair = [(0.25, 0.15, 0.1), (0.35, 0.2, 0.12), (0.15, 0.1, 0.08)]
    return skin, hair


def _reference_sets():
    skin = [(0.55, 0.38, 0.28), (0.45, 0.3, 0.22), (0.62, 0.45, 0.33)]
    hair = [(0.85, 0.7, 0.4), (0.75, 0.6, 0.3), (0.9, 0.8, 0.55), (0.7, 0.55, 0.35)]
    return skin, hair


def _source():
    return _portrait(*_source_sets())


def _reference():
    return _portrait(*_reference_sets(), seed=1, border=((0.5, 0.35, 0.25), (0.8, 0.65, 0.35)))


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


def _halves(skin, hair, seed=0):
    """A PVG split by a vertical skin|hair border (skin left, hair right),
    each half holding vertical curves of its colour set."""
    rng = np.random.default_rng(seed)
    pvg = HierarchicalPVG(SIZE, SIZE)
    # walking down x = 31.5 the left side is +x: hair to the right
    pvg.add_curve([(31.5, -0.5), (31.5, 63.5)], left=hair[0], right=skin[0], label="hair",
                  side_labels=("hair", "skin"))
    for k, colour in enumerate(skin):
        x = 4 + 26 * k / (len(skin) - 1)
        pvg.add_curve([(x, 4), (x + 0.5, 30), (x, 59)], left=colour, right=colour, label="skin")
    for k, colour in enumerate(hair):
        x = 36 + 24 * k / (len(hair) - 1)
        pvg.add_curve([(x, 4), (x - 0.5, 30), (x, 59)], left=colour, right=colour, label="hair")
    pvg.set_field("residual", rng.normal(0, 0.01, (SIZE, SIZE, 3)))
    return pvg


HALF = {"skin": np.s_[:, :31], "hair": np.s_[:, 33:]}


def _half_means(pvg):
    image = render(pvg)
    return {part: rgb_to_lab(image[cols]).reshape(-1, 3).mean(0) for part, cols in HALF.items()}


def test_part_map_is_the_side_of_the_nearest_curve():
    src = _halves(*_source_sets())
    codes, names = part_map(src, 1.0)
    labels = np.array(names, dtype=object)[codes]
    assert names == ["hair", "skin"]
    assert np.all(labels[HALF["skin"]] == "skin") and np.all(labels[HALF["hair"]] == "hair")


@pytest.mark.parametrize("lightness", [0.0, 0.5, 1.0])
def test_each_part_moves_to_the_reference_pixels(lightness):
    # Barycentric OMT conserves mass, so the mapped pixels' mean is the
    # reference's: hue and chroma reach it, the mean lightness by `lightness`.
    src, ref = _halves(*_source_sets()), _halves(*_reference_sets(), seed=1)
    before, target = _half_means(src), _half_means(ref)
    after = _half_means(transfer_colors(src, ref, lightness=lightness))
    for part in HALF:
        a, b, out = before[part], target[part], after[part]
        moved = (out[0] - a[0]) / (b[0] - a[0])
        assert abs(moved - lightness) < 0.15, (part, moved)
        if lightness == 1.0:
            assert np.linalg.norm(out - b) < 0.2 * np.linalg.norm(a - b), (part, a, b, out)



@pytest.mark.parametrize("lightness", [{"hair": 1.0, "nose": 0.0}, "hair=1, nose=0"])
def test_lightness_per_part(lightness):
    # Naming the nose names the skin's group; each part's lightness moves by
    # its own share (the hair's hue and chroma in full as well); a part not
    # named takes the default share.
    src, ref = _halves(*_source_sets()), _halves(*_reference_sets(), seed=1)
    before, target = _half_means(src), _half_means(ref)
    after = _half_means(transfer_colors(src, ref, lightness=lightness))
    for part, share in (("hair", 1.0), ("skin", 0.0)):
        a, b, out = before[part], target[part], after[part]
        assert abs((out[0] - a[0]) / (b[0] - a[0]) - share) < 0.15, (part, a, b, out)
    a, b, out = before["hair"], target["hair"], after["hair"]
    assert np.linalg.norm(out[1:] - b[1:]) < 0.3 * np.linalg.norm(a[1:] - b[1:])
    unnamed = transfer_colors(src, ref, lightness={"hair": 1.0})
    default = transfer_colors(src, ref)
    skin = [i for i, c in enumerate(src.curves) if c.side_labels == ("skin", "skin")]
    assert skin
    for i in skin:
        np.testing.assert_array_equal(unnamed.curves[i].left, default.curves[i].left)


@pytest.mark.parametrize("lightness, message", [
    ("hair=1,skin", "lightness 'skin': expected PART=SHARE, e.g. hair=1"),
    ("hair=x", "lightness of 'hair' must be a number in [0, 1], got 'x'"),
    ({"hair": 2}, "lightness of 'hair' must be in [0, 1], got 2"),
    ("dark", "lightness must be a number in [0, 1], got 'dark'"),
])
def test_bad_lightness_is_one_clear_error(lightness, message):
    with pytest.raises(InputError) as err:
        transfer_colors(_source(), _reference(), lightness=lightness)
    assert str(err.value) == message

def test_border_curves_move_each_side_by_its_own_part():
    src, ref = _halves(*_source_sets()), _halves(*_reference_sets(), seed=1)
    out = transfer_colors(src, ref, lightness=1.0)
    target = _half_means(ref)
    border = out.curves[0]                       # left side hair, right side skin
    hair_side, skin_side = rgb_to_lab(border.left).mean(0), rgb_to_lab(border.right).mean(0)
    # Each side lands nearer the reference's pixels of its own part than the other's.
    assert np.linalg.norm(hair_side - target["hair"]) < np.linalg.norm(hair_side - target["skin"])
    assert np.linalg.norm(skin_side - target["skin"]) < np.linalg.norm(skin_side - target["hair"])
    assert not np.allclose(src.curves[0].left, border.left)
    assert not np.allclose(src.curves[0].right, border.right)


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


@pytest.mark.parametrize("name", ["strength", "lightness"])
@pytest.mark.parametrize("bad", [-0.1, 1.5, "x", float("nan")])
def test_bad_strength_or_lightness(name, bad):
    with pytest.raises(InputError, match=f"{name} must be (a number )?in \\[0, 1\\], got"):
        transfer_colors(_source(), _reference(), **{name: bad})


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


def _hair_with_wall_sides():
    # Dark strands, and outlines both of whose sides a parser called hair,
    # one side on a white wall: so much wall that the hair's colour model
    # takes white in (membership ≈ 1).
    pvg = HierarchicalPVG(SIZE, SIZE)
    for i, t in enumerate(np.linspace(0.1, 0.5, 6)):          # shadow to highlight
        pvg.add_curve([(4, 4 + 4 * i), (60, 4 + 4 * i)], left=(t, 0.6 * t, 0.4 * t),
                      right=(1.3 * t, 0.8 * t, 0.5 * t), label="hair")
    for i in range(3):
        pvg.add_curve([(4, 30 + 4 * i), (60, 30 + 4 * i)], left=(0.22, 0.12, 0.07),
                      right=(0.92, 0.91, 0.9), label="hair")
    strand = pvg.add_curve([(4, 50), (60, 50)], left=(0.2, 0.12, 0.08), right=(0.45, 0.3, 0.2),
                           label="hair")
    return pvg, strand


def test_outside_vertices_are_the_far_side_of_a_two_material_edge():
    from pvgcl.edit.transfer import SIDE_CONTRAST, outside_vertices, part_model, part_sides
    pvg, strand = _hair_with_wall_sides()
    sides = part_sides(pvg)["hair"][::-1]                 # any order of the sides
    model = part_model(pvg, sides)
    assert model.membership(rgb_to_lab(np.array([[0.92, 0.91, 0.9]])))[0] > 0.5
    colours = [pvg.curves[i].left if s == 0 else pvg.curves[i].right for i, s in sides]
    lab = rgb_to_lab(np.concatenate(colours))
    outside = outside_vertices([(key, len(c)) for key, c in zip(sides, colours)], lab, model)
    expected = np.concatenate([np.full(len(c), 6 <= i < 9 and s == 1)
                               for (i, s), c in zip(sides, colours)])
    np.testing.assert_array_equal(outside, expected)
    assert np.linalg.norm(rgb_to_lab(strand.left) - rgb_to_lab(strand.right), axis=1).max() \
        < SIDE_CONTRAST                                  # a strand's edge is within the part


def test_a_wall_side_labelled_hair_keeps_its_colour():
    pvg, _ = _hair_with_wall_sides()
    out = recolor(pvg, "hair", color="#2a2a6b")
    for i in range(6, 9):
        np.testing.assert_array_equal(out.curves[i].right, pvg.curves[i].right)   # the wall
        assert not np.allclose(out.curves[i].left, pvg.curves[i].left, atol=0.02)
    for i in (0, 9):                                     # strands: both sides move
        assert not np.allclose(out.curves[i].left, pvg.curves[i].left, atol=0.02)
        assert not np.allclose(out.curves[i].right, pvg.curves[i].right, atol=0.02)


def test_a_lipstick_leaves_the_teeth_alone():
    """Curves between the lips and the mouth (teeth): a lip recolour moves the
    lip sides only.  The mouth was grouped with the lips, and warm teeth near
    the lips' colour were tinted with them."""
    pvg = HierarchicalPVG(SIZE, SIZE)
    for i in range(4):
        pvg.add_curve([(4, 10 + 4 * i), (60, 10 + 4 * i)], left=(0.72, 0.38, 0.36),
                      right=(0.85, 0.72, 0.66), side_labels=("lip", "mouth"))
    pvg.add_curve([(4, 50), (60, 50)], left=(0.8, 0.6, 0.5), right=(0.7, 0.36, 0.34),
                  side_labels=("skin", "lip"))
    out = recolor(pvg, "lip", color="#c02040")
    for before, after in zip(pvg.curves[:4], out.curves[:4]):
        assert not np.allclose(after.left, before.left, atol=0.02)     # the lip side moved
        np.testing.assert_array_equal(after.right, before.right)       # the teeth did not
    np.testing.assert_array_equal(out.curves[4].left, pvg.curves[4].left)   # nor the skin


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
    assert main(["transfer", str(src), str(ref), "-o", str(out), "--lightness", "1.5"]) == 2
    assert capsys.readouterr().err.strip() == "pvgcl: error: lightness must be in [0, 1], got 1.5"
    assert main(["transfer", str(src), str(ref), "-o", str(out), "--lightness", "hair=1"]) == 0
    assert main(["transfer", str(src), str(ref), "-o", str(out), "--lightness", "hair:1"]) == 2
    assert capsys.readouterr().err.strip().endswith(
        "pvgcl: error: lightness must be a number in [0, 1], got 'hair:1'")
    assert main(["recolor", str(src), "--part", "hair", "--color", "#6b3a2a", "-o", str(out)]) == 0
    assert main(["recolor", str(src), "--part", "hair", "--color", "#zz0000", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("pvgcl: error: bad colour '#zz0000': use '#rrggbb', '#rgb' or 'r,g,b' "
                           "with numbers in [0, 1]")
