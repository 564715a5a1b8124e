"""Facial landmarks from labelled curves, and the expression helpers built on them."""
import numpy as np
import pytest

import pvgcl
from pvgcl.edit import landmarks, open_eyes, raise_brows, smile
from pvgcl.edit.expression import BROW_RAISE, LID_RAISE, SMILE_LIFT
from pvgcl.edit.landmarks import LANDMARK_NAMES
from pvgcl.errors import InputError
from pvgcl.model import HierarchicalPVG


def ellipse(cx, cy, rx, ry, n=24):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], axis=1)
    return np.vstack([pts, pts[:1]])


@pytest.fixture
def face():
    """A cartoon face with labelled curves and a skin-coloured residual-free top level."""
    pvg = HierarchicalPVG(128, 128)
    skin, dark = (0.8, 0.6, 0.5), (0.2, 0.1, 0.1)
    pvg.add_curve(ellipse(64, 92, 20, 6), dark, skin, label="lip")
    for cx in (40, 88):
        pvg.add_curve(ellipse(cx, 50, 10, 4), dark, skin, label="eye")
        pvg.add_curve([(cx - 12, 38), (cx, 35), (cx + 12, 38)], dark, skin, label="brow")
    pvg.add_curve([(60, 60), (64, 75), (68, 60)], dark, skin, label="nose")
    pvg.add_curve([(30, 110), (64, 118), (98, 110)], skin, (0.1, 0.3, 0.6),
                  side_labels=("skin", "background"))
    return pvg


def test_landmarks_come_from_the_labelled_curves(face):
    lm = landmarks(face)
    assert np.allclose(lm["mouth_left"], (44, 92)) and np.allclose(lm["mouth_right"], (84, 92))
    assert np.allclose(lm["upper_lip"], (64, 86), atol=0.5)
    assert np.allclose(lm["lower_lip"], (64, 98), atol=0.5)
    assert np.allclose(lm["eye_left_outer"], (30, 50)) and np.allclose(lm["eye_left_inner"], (50, 50))
    assert np.allclose(lm["eye_right_inner"], (78, 50)) and np.allclose(lm["eye_right_outer"], (98, 50))
    assert np.allclose(lm["eye_left_top"], (40, 46), atol=0.5)
    assert np.allclose(lm["eye_right_centre"], (88, 50), atol=0.5)
    assert np.allclose(lm["brow_left_outer"], (28, 38)) and np.allclose(lm["brow_right_centre"], (88, 35))
    assert np.allclose(lm["chin"], (64, 118))
    assert lm["nose_tip"][1] > 70
    assert set(lm.source.values()) == {"curves"}


def test_no_labels_and_no_detector_is_one_clear_error():
    pvg = HierarchicalPVG(32, 32)
    pvg.add_curve([(1, 1), (30, 30)], (0, 0, 0), (1, 1, 1), label="skin")
    with pytest.raises(InputError, match="found no face: this PVG has no curves labelled lip"):
        landmarks(pvg)


def test_smile_lifts_the_mouth_corners_and_pins_the_rest(face):
    out = smile(face, 0.5)
    lip_before, lip_after = face.curves[0].points, out.curves[0].points
    left = np.argmin(lip_before[:, 0])
    rise = SMILE_LIFT * 0.5 * 40
    assert lip_after[left, 1] == pytest.approx(92 - rise, abs=0.3)
    # the lip centres and the eyes stay
    top = np.argmin(lip_before[:, 1])
    assert np.allclose(lip_after[top], lip_before[top], atol=0.3)
    assert np.allclose(out.curves[1].points, face.curves[1].points, atol=0.5)
    frown = smile(face, -0.5)
    assert frown.curves[0].points[left, 1] == pytest.approx(92 + rise, abs=0.3)


def test_open_eyes_and_raise_brows_move_their_part(face):
    lm = landmarks(face)
    opened = landmarks(open_eyes(face, 1.0))
    assert opened["eye_left_top"][1] == pytest.approx(lm["eye_left_top"][1] - LID_RAISE * 20, abs=0.5)
    assert np.allclose(opened["mouth_left"], lm["mouth_left"], atol=0.2)
    raised = landmarks(raise_brows(face, 1.0))
    assert raised["brow_right_centre"][1] == pytest.approx(35 - BROW_RAISE * 48, abs=0.5)
    assert np.allclose(raised["eye_right_inner"], lm["eye_right_inner"], atol=0.2)
    with pytest.raises(InputError, match=r"amount must be a number in \[-3, 3\], got 10"):
        smile(face, 10)


def unlabelled_portrait(shared_data):
    """A shared portrait as a PVG whose curves carry no part labels (all in the top level)."""
    import cv2
    from pvgcl.vectorization.fields import top_fields
    from pvgcl.rasterize import rasterize_base
    photo = pvgcl.read_image(shared_data / "portraits" / "celebahq_test_0.jpg")
    photo = cv2.resize(photo, (256, 256), interpolation=cv2.INTER_AREA)
    pvg = HierarchicalPVG(256, 256)
    pvg.add_curve([(2, 2), (2, 250)], (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    mask, values = rasterize_base(pvg)
    top_fields(photo, photo, mask, values).add_to(pvg)
    return pvg


def test_the_built_in_locator_finds_a_face_without_labels_or_model(shared_data):
    lm = landmarks(unlabelled_portrait(shared_data))
    assert set(lm) == set(LANDMARK_NAMES) and set(lm.source.values()) == {"estimated"}
    assert lm["eye_left_centre"][1] < lm["nose_tip"][1] < lm["mouth_left"][1] < lm["chin"][1]
    assert lm["eye_left_centre"][0] < lm["eye_right_centre"][0]


def test_the_detector_finds_a_face_without_labels(shared_data):
    model = shared_data.parent / "models" / "face_detection_yunet_2026may.onnx"
    if not model.is_file():
        pytest.skip("the optional YuNet model is absent")
    lm = landmarks(unlabelled_portrait(shared_data), detector=model)
    assert lm.source["mouth_left"] == "detector" and lm.source["chin"] == "estimated"
    assert lm["eye_left_centre"][1] < lm["nose_tip"][1] < lm["mouth_left"][1] < lm["chin"][1]
    assert lm["eye_left_centre"][0] < lm["eye_right_centre"][0]
