"""Named facial points of a PVG: handles a person can find.

:func:`landmarks` reads them from the curves' semantic labels (``lip``,
``eye``, ``brow``, ``nose``; the vectorizer labels curves from its face
parsing) and, for parts without labelled curves, from the face locator the
built-in parser uses, run on the PVG's render: the optional YuNet face
detector (``cv2.FaceDetectorYN``), else OpenCV's bundled Haar cascade (no
weights to supply).  YuNet gives the eye centres, the nose tip and the mouth
corners (marked ``"detector"``); the Haar box places them by average
proportions, and every other point is placed from those five by average face
proportions (both marked ``"estimated"``).

Names say the side *in the image* (``left`` = smaller ``x``), so a
portrait's own right eye is ``eye_left``.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError

#: Every name :func:`landmarks` can return.
LANDMARK_NAMES = (
    "mouth_left", "mouth_right", "upper_lip", "lower_lip",
    "eye_left_outer", "eye_left_inner", "eye_left_top", "eye_left_bottom", "eye_left_centre",
    "eye_right_inner", "eye_right_outer", "eye_right_top", "eye_right_bottom",
    "eye_right_centre",
    "brow_left_outer", "brow_left_inner", "brow_left_centre",
    "brow_right_inner", "brow_right_outer", "brow_right_centre",
    "nose_tip", "chin",
)
#: A labelled part needs this many curve vertices to be trusted.
MIN_PART_POINTS = 3
#: Average proportions, in units of the distance between the eye centres,
#: that place the points YuNet does not give.
EYE_HALF_WIDTH = 0.2
EYE_HALF_HEIGHT = 0.07
BROW_RISE = 0.3
BROW_HALF_WIDTH = 0.28
LIP_HALF_HEIGHT = 0.1
CHIN_BELOW_MOUTH = 0.6
#: Jaw-contour parts: a curve between skin and one of these outlines the face.
_OUTSIDE_FACE = ("background", "neck", "hair", "cloth")


class Landmarks(dict):
    """Named points ``name → (x, y)`` (float64 arrays), plus where each came from.

    Attributes
    ----------
    source : dict
        ``name → "curves" | "detector" | "estimated"``.
    """

    def __init__(self):
        super().__init__()
        self.source = {}

    def put(self, name, point, source):
        self[name] = np.asarray(point, dtype=np.float64)
        self.source[name] = source


def landmarks(pvg, detector=None) -> Landmarks:
    """Named facial points of a portrait PVG (see :data:`LANDMARK_NAMES`).

    Parameters
    ----------
    pvg : HierarchicalPVG
    detector : path, optional
        YuNet ONNX model (``face_detection_yunet_*.onnx``) for the parts
        that have no labelled curves; without it the built-in Haar locator
        places them.

    Returns
    -------
    Landmarks
        A dict of ``(x, y)`` pixel points; ``.source`` says how each was found.

    Raises
    ------
    InputError
        When neither labelled curves nor the detector find a face.
    """
    found = Landmarks()
    _from_curves(pvg, found)
    if not all(n in found for n in LANDMARK_NAMES):
        _from_face_locator(pvg, detector, found)
    if not found:
        raise InputError("found no face: this PVG has no curves labelled lip, eye, brow or nose "
                         "(vectorize it with a face parsing) and the face locator found no face "
                         "in its render (try detector=path of a YuNet ONNX model)")
    return found


def _points(pvg, *labels):
    curves = pvg.curves_by_label(*labels)
    return np.vstack([c.points for c in curves]) if curves else np.zeros((0, 2))


def _from_curves(pvg, found):
    lips = _points(pvg, "lip", "mouth")
    if len(lips) >= MIN_PART_POINTS:
        left, right = lips[np.argmin(lips[:, 0])], lips[np.argmax(lips[:, 0])]
        mid = 0.5 * (left[0] + right[0])
        band = lips[np.abs(lips[:, 0] - mid) <= 0.15 * max(right[0] - left[0], 1.0)]
        found.put("mouth_left", left, "curves")
        found.put("mouth_right", right, "curves")
        found.put("upper_lip", (mid, band[:, 1].min()), "curves")
        found.put("lower_lip", (mid, band[:, 1].max()), "curves")
    centre_x = found["upper_lip"][0] if "upper_lip" in found else None
    for part in ("eye", "brow"):
        pts = _points(pvg, part)
        for side, group in _two_sides(pts, centre_x).items():
            _part_points(found, part, side, group)
    nose = _points(pvg, "nose")
    if len(nose) >= MIN_PART_POINTS:
        found.put("nose_tip", (np.median(nose[:, 0]), np.percentile(nose[:, 1], 90)), "curves")
    _chin_from_curves(pvg, found)


def _two_sides(pts, centre_x):
    """Split a pair of parts (eyes, brows) at the face's centre line."""
    if len(pts) < 2 * MIN_PART_POINTS:
        return {}
    if centre_x is None:
        xs = np.sort(pts[:, 0])
        gap = np.argmax(np.diff(xs))
        centre_x = 0.5 * (xs[gap] + xs[gap + 1])
    groups = {"left": pts[pts[:, 0] < centre_x], "right": pts[pts[:, 0] >= centre_x]}
    return {k: g for k, g in groups.items() if len(g) >= MIN_PART_POINTS}


def _part_points(found, part, side, pts):
    lo, hi = pts[np.argmin(pts[:, 0])], pts[np.argmax(pts[:, 0])]
    outer, inner = (lo, hi) if side == "left" else (hi, lo)
    name = f"{part}_{side}"
    found.put(f"{name}_outer", outer, "curves")
    found.put(f"{name}_inner", inner, "curves")
    mid = 0.5 * (lo[0] + hi[0])
    band = pts[np.abs(pts[:, 0] - mid) <= 0.2 * max(hi[0] - lo[0], 1.0)]
    if part == "eye":
        found.put(f"{name}_top", (mid, band[:, 1].min()), "curves")
        found.put(f"{name}_bottom", (mid, band[:, 1].max()), "curves")
        found.put(f"{name}_centre", (mid, 0.5 * (band[:, 1].min() + band[:, 1].max())), "curves")
    else:
        found.put(f"{name}_centre", (mid, band[:, 1].min()), "curves")


def _chin_from_curves(pvg, found):
    if "lower_lip" not in found:
        return
    jaw = [c for c in pvg.curves
           if "skin" in c.side_labels and set(c.side_labels) & set(_OUTSIDE_FACE)]
    if not jaw:
        return
    pts = np.vstack([c.points for c in jaw])
    width = found["mouth_right"][0] - found["mouth_left"][0]
    lip = found["lower_lip"]
    below = pts[(np.abs(pts[:, 0] - lip[0]) <= 0.5 * width) & (pts[:, 1] > lip[1] + 0.2 * width)
                & (pts[:, 1] < lip[1] + 2.5 * width)]
    if len(below):
        found.put("chin", below[np.argmin(below[:, 1])], "curves")


def _from_face_locator(pvg, detector, found):
    from ..renderer import render
    from ..vectorization.parsing import locate_face

    face = locate_face(render(pvg), detector)
    if face is None:
        return
    located = "detector" if face["source"] == "yunet" else "estimated"
    eye_l, eye_r, nose, mouth_l, mouth_r = (np.asarray(p, np.float64) for p in face["landmarks"])
    if eye_l[0] > eye_r[0]:
        eye_l, eye_r = eye_r, eye_l
    if mouth_l[0] > mouth_r[0]:
        mouth_l, mouth_r = mouth_r, mouth_l
    across = eye_r - eye_l
    d = float(np.hypot(*across))
    along = across / max(d, 1e-9)
    up = np.array([along[1], -along[0]])          # perpendicular, towards the brows

    def add(name, point, source="estimated"):
        if name not in found:
            found.put(name, point, source)

    mouth_mid = 0.5 * (mouth_l + mouth_r)
    add("mouth_left", mouth_l, located)
    add("mouth_right", mouth_r, located)
    add("upper_lip", mouth_mid + LIP_HALF_HEIGHT * d * up)
    add("lower_lip", mouth_mid - LIP_HALF_HEIGHT * d * up)
    add("nose_tip", nose, located)
    add("chin", mouth_mid - CHIN_BELOW_MOUTH * d * up)
    for side, centre, outward in (("left", eye_l, -along), ("right", eye_r, along)):
        add(f"eye_{side}_centre", centre, located)
        add(f"eye_{side}_outer", centre + EYE_HALF_WIDTH * d * outward)
        add(f"eye_{side}_inner", centre - EYE_HALF_WIDTH * d * outward)
        add(f"eye_{side}_top", centre + EYE_HALF_HEIGHT * d * up)
        add(f"eye_{side}_bottom", centre - EYE_HALF_HEIGHT * d * up)
        brow = centre + BROW_RISE * d * up
        add(f"brow_{side}_centre", brow)
        add(f"brow_{side}_outer", brow + BROW_HALF_WIDTH * d * outward - 0.05 * d * up)
        add(f"brow_{side}_inner", brow - BROW_HALF_WIDTH * d * outward - 0.03 * d * up)
