"""Which curves a portrait keeps, and what each one is (paper §4).

Curves are ranked by saliency (edge strength and length, the person before
its background, the DC mask's material features first) within a length
budget; the face gets an allowance of its own for its short, faint features
(:func:`face_saliency`).  Each curve is labelled from the parsing map: the
part it bounds and the part on each side (:func:`curve_labels`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..parsing import CURVE_LABEL_PRIORITY, curve_label
from ...labels import EYEGLASSES, FACE, parts_mask
from .sides import left_normals, open_polyline

#: Shortest kept curve as a fraction of the image diagonal (≥ MIN_LENGTH_PX).
MIN_LENGTH_FRACTION = 0.012
MIN_LENGTH_PX = 6.0
#: Total curve length budget as a fraction of the pixel count (two sides ⇒
#: about twice as many Dirichlet pixels).
LENGTH_BUDGET = 0.02
#: Curves shorter than this many minimum lengths rank lower in the budget.
SALIENT_LENGTH = 4.0
#: Ranking boosts: curves on the person (label not background) and curves
#: in the DC mask (material features) go before background clutter.
PORTRAIT_BOOST = 1.5
MASK_BOOST = 1.25
#: Face saliency (:func:`face_saliency`): ranking boosts of curves inside the
#: face (its features) and of curves near it (face and hair contours), as a
#: weight averaged along the curve.
FACE_INTERIOR_BOOST = 3.0
#: The face's allowance on top of the length budget, as a fraction of it:
#: only curves near the face may use it (DC pixels stay under 5 %).
FACE_EXTRA_BUDGET = 0.1
FACE_NEAR_BOOST = 2.0
#: The face's interior is the face eroded by this fraction of its size
#: (√area); "near" is the face dilated by FACE_NEAR_FRACTION of it.
FACE_INSET_FRACTION = 0.04
FACE_NEAR_FRACTION = 0.12
#: Shortest kept curve touching the face: this fraction of the face size,
#: at least FACE_MIN_LENGTH_PX (and never above the global minimum length).
FACE_MIN_LENGTH_FRACTION = 0.05
FACE_MIN_LENGTH_PX = 4.0
#: Curve labels of facial features (from a full parsing map) and their boost.
FEATURE_NAMES = frozenset({"eye", "brow", "lip", "mouth", "nose"})
FEATURE_BOOST = 1.5
#: CelebAMask-HQ ids that make up the face (skin, nose, glasses, eyes, brows,
#: mouth, lips); the coarse parser's skin blob also holds the neck.
FACE_IDS = FACE + (EYEGLASSES,)
#: Face components smaller than this fraction of the largest one are ignored.
FACE_COMPONENT_FRACTION = 0.25
#: Longer side of the grid the face's shape is worked out on.
FACE_WORK_SIDE = 256
#: Label sampling offset from the curve, pixels (both sides).
LABEL_OFFSET = 3.0


def default_min_length(shape) -> float:
    """Shortest kept curve for an image size: MIN_LENGTH_FRACTION of the diagonal."""
    return max(MIN_LENGTH_PX, MIN_LENGTH_FRACTION * math.hypot(shape[0], shape[1]))


@dataclass
class Piece:
    """A candidate curve: a traced chain, or a run of it of one DC-mask membership.

    Attributes
    ----------
    xy : (N, 2) float64
        Dense vertices ``(x, y)``; a closed piece does not repeat its first one.
    closed : bool
    in_mask : bool
        Whether the piece lies in the DC mask.
    strength : float
        Mean edge strength along it.
    length : float
        Length, pixels.
    min_length : float
        Shortest length it may have (smaller near the face).
    """

    xy: np.ndarray
    closed: bool
    in_mask: bool
    strength: float
    length: float
    min_length: float

    @property
    def dense(self) -> np.ndarray:
        """The vertices, a closed piece's first one repeated last."""
        return np.vstack([self.xy, self.xy[:1]]) if self.closed else self.xy


@dataclass
class CurveLabels:
    """What a curve bounds: ``label`` (the part named by most of its points)
    and ``sides`` (the most frequent part on its left and on its right)."""

    label: str
    sides: tuple


def salience(piece: Piece, min_length: float) -> float:
    """Ranking score of a piece: √strength, lowered for pieces shorter than
    SALIENT_LENGTH minimum lengths."""
    return (math.sqrt(piece.strength)
            * math.sqrt(min(1.0, piece.length / (SALIENT_LENGTH * min_length))))


def select(pieces, labelled, budget, min_length, face=None) -> list:
    """Indices of the kept pieces, the most salient first.

    The plain ranking (strength, then length: short pieces are clutter more
    often than features; the person before its background) sees only pieces
    of the global minimum length, so everything it keeps is what it keeps
    without a face.  Then the face's allowance: the face's pieces left out
    (its features are short and faint next to a flag or a suit), ranked by
    their face weight (features inside it first, then the face and hair
    contours around it), fill FACE_EXTRA_BUDGET more.

    Parameters
    ----------
    pieces : list of Piece
    labelled : list of CurveLabels
        One per piece.
    budget : float
        Largest total length, pixels.
    min_length : float
        The global minimum length.
    face : FaceSaliency, optional
    """
    base_score = np.array([salience(p, min_length)
                           * (PORTRAIT_BOOST if lab.label != "background" else 1.0)
                           * (MASK_BOOST if p.in_mask else 1.0)
                           for p, lab in zip(pieces, labelled)])
    length = np.array([p.length for p in pieces], np.float64)
    taken = np.zeros(len(pieces), bool)
    order = np.argsort(-base_score, kind="stable")
    used = 0.0
    for i in order:
        if length[i] < min_length or used + length[i] > budget:
            continue
        used += length[i]
        taken[i] = True
    if face is not None and len(pieces):
        face_w = face.weights([p.xy for p in pieces])
        feature = np.array([FEATURE_BOOST if lab.label in FEATURE_NAMES else 1.0
                            for lab in labelled])
        face_score = np.array([salience(p, p.min_length) * (MASK_BOOST if p.in_mask else 1.0)
                               for p in pieces])
        face_score *= face_w * feature
        extra = FACE_EXTRA_BUDGET * budget
        for i in np.argsort(-face_score, kind="stable"):
            if taken[i] or face_w[i] <= 1.0 + 1e-6:
                continue
            if length[i] > extra:
                continue
            extra -= length[i]
            taken[i] = True
    return [int(i) for i in order if taken[i]]


@dataclass
class FaceSaliency:
    """Where the face is, for ranking curves (see :func:`face_saliency`).

    Attributes
    ----------
    weight : (H, W) float32
        FACE_INTERIOR_BOOST inside the face, FACE_NEAR_BOOST around it, 1 elsewhere.
    near : (H, W) bool
        The face dilated (weight > 1).
    box : (x0, y0, x1, y1)
        Bounding box of the face (undilated), pixels.
    size : float
        √area of the face, pixels.
    min_length : float
        Shortest kept curve near the face.
    """

    weight: np.ndarray
    near: np.ndarray
    box: tuple
    size: float
    min_length: float

    def weights(self, polylines) -> np.ndarray:
        """Mean weight along each (x, y) polyline."""
        if not polylines:
            return np.ones(0)
        h, w = self.weight.shape
        lengths = np.fromiter((len(p) for p in polylines), np.int64, len(polylines))
        xy = np.rint(np.vstack(polylines)).astype(np.int64)
        vals = self.weight[np.clip(xy[:, 1], 0, h - 1), np.clip(xy[:, 0], 0, w - 1)]
        cid = np.repeat(np.arange(len(polylines)), lengths)
        return np.bincount(cid, weights=vals, minlength=len(polylines)) / np.maximum(lengths, 1)


def face_saliency(labels, min_length=None):
    """The face of a label map and a ranking weight that favours it.

    The face is the union of the :data:`FACE_IDS` components at least
    :data:`FACE_COMPONENT_FRACTION` of the largest one, holes filled (eyes
    and mouth of a coarse parse are holes of the skin).  Its size is √area,
    whatever the portrait's framing, so a small face (the astronaut's) gets
    a minimum curve length that fits its features and a CelebA-HQ close-up
    one near the global minimum.

    Returns
    -------
    FaceSaliency or None
        None when the labels hold no face.
    """
    lab = np.asarray(labels)
    h, w = lab.shape
    face = parts_mask(lab, FACE_IDS).astype(np.uint8)
    if not face.any():
        return None
    # the shape work runs on a coarse grid (the face is large and smooth)
    factor = min(1.0, FACE_WORK_SIDE / max(h, w))
    wh, ww = max(1, round(h * factor)), max(1, round(w * factor))
    small = (cv2.resize(face, (ww, wh), interpolation=cv2.INTER_AREA) if factor < 1
             else face)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + np.flatnonzero(areas >= FACE_COMPONENT_FRACTION * areas.max())
    small = np.isin(comp, keep).astype(np.uint8)
    # fill holes: the background is what a flood from outside reaches
    pad = np.pad(1 - small, 1, constant_values=1)
    ff = np.zeros((wh + 4, ww + 4), np.uint8)
    cv2.floodFill(pad, ff, (0, 0), 2)
    small = (pad[1:-1, 1:-1] != 2).astype(np.uint8)
    sx, sy = w / ww, h / wh
    area = float(small.sum()) * sx * sy
    if area < 16:
        return None
    size = math.sqrt(area)
    scale = math.sqrt(sx * sy)
    inset = max(1.0, FACE_INSET_FRACTION * size / scale)
    reach = max(2.0, FACE_NEAR_FRACTION * size / scale)
    inside = cv2.distanceTransform(small, cv2.DIST_L2, 3)
    outside = cv2.distanceTransform(1 - small, cv2.DIST_L2, 3)
    weight = np.ones((wh, ww), np.float32)
    weight[outside <= reach] = FACE_NEAR_BOOST
    weight[inside > inset] = FACE_INTERIOR_BOOST
    if factor < 1:
        weight = cv2.resize(weight, (w, h), interpolation=cv2.INTER_NEAREST)
    near = weight > 1.0
    ys, xs = np.nonzero(small)
    box = (int(xs.min() * sx), int(ys.min() * sy),
           int(math.ceil((xs.max() + 1) * sx)), int(math.ceil((ys.max() + 1) * sy)))
    if min_length is None:
        min_length = default_min_length((h, w))
    face_min = min(min_length, max(FACE_MIN_LENGTH_PX, FACE_MIN_LENGTH_FRACTION * size))
    return FaceSaliency(weight, near, box, size, face_min)


def _pair_names():
    """The curve label of each (side, side) pair of CelebAMask-HQ ids < 32, as
    a (32, 32) table of indices into the label names, and the names."""
    names = list(dict.fromkeys(CURVE_LABEL_PRIORITY))
    table = np.zeros((32, 32), np.int64)
    for i in range(32):
        for j in range(32):
            table[i, j] = names.index(curve_label((i, j)))
    return table, names


_PAIR_TABLE, _PAIR_LABELS = _pair_names()


def curve_labels(lab: np.ndarray, curves) -> list:
    """Per curve, the most frequent per-point label (a point names the part it
    bounds) and the most frequent part on each side.

    Parameters
    ----------
    lab : (H, W) int
        CelebAMask-HQ label ids.
    curves : list of ((N, 2) float64, bool)
        Dense polylines ``(x, y)`` and whether each is closed.

    Returns
    -------
    list of CurveLabels
    """
    table, names = _PAIR_TABLE, _PAIR_LABELS
    h, w = lab.shape
    if not curves:
        return []
    cores = [open_polyline(d, c) for d, c in curves]
    allp = np.vstack(cores)
    normal = left_normals(cores, [c for _, c in curves])
    side = []
    for sign in (1.0, -1.0):
        q = np.rint(allp + sign * LABEL_OFFSET * normal).astype(np.int64)
        side.append(np.clip(lab[np.clip(q[:, 1], 0, h - 1), np.clip(q[:, 0], 0, w - 1)], 0, 31))
    lengths = np.fromiter((len(c) for c in cores), np.int64, len(cores))
    cid = np.repeat(np.arange(len(cores)), lengths)

    def majority(ids):
        # votes per (curve, name); the most frequent name, the first on ties
        votes = np.bincount(cid * len(names) + ids, minlength=len(cores) * len(names))
        return [names[int(i)] for i in np.argmax(votes.reshape(len(cores), len(names)), axis=1)]

    # the part of one side alone: the pair (id, id)
    both = majority(table[side[0], side[1]])
    left = majority(table[side[0], side[0]])
    right = majority(table[side[1], side[1]])
    return [CurveLabels(b, (l, r)) for b, l, r in zip(both, left, right)]
