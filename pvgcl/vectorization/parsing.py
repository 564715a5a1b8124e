"""Face-parsing labels: the CelebAMask-HQ ids and a built-in coarse parser.

The vectorizer labels each diffusion curve with the facial part it bounds
(``"hair"``, ``"eye"``, …) so that semantic edits can select curves.  Labels
come from a CelebAMask-HQ label map when the user gives one, else from
:func:`coarse_parse`: skin / hair / background (plus neck and cloth below
the chin) from a colour model and portrait geometry, optionally guided by
OpenCV's YuNet face detector.
"""
from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

#: CelebAMask-HQ label id → name.
LABELS = {
    0: "background", 1: "skin", 2: "nose", 3: "eyeglasses", 4: "left_eye", 5: "right_eye",
    6: "left_brow", 7: "right_brow", 8: "left_ear", 9: "right_ear", 10: "mouth",
    11: "upper_lip", 12: "lower_lip", 13: "hair", 14: "hat", 15: "earring", 16: "necklace",
    17: "neck", 18: "cloth",
}
#: CelebAMask-HQ label id → the curve label of :data:`pvgcl.model.CURVE_LABELS`.
CURVE_LABEL_OF = {
    0: "background", 1: "skin", 2: "nose", 3: "eyeglasses", 4: "eye", 5: "eye", 6: "brow",
    7: "brow", 8: "ear", 9: "ear", 10: "mouth", 11: "lip", 12: "lip", 13: "hair", 14: "hat",
    15: "earring", 16: "necklace", 17: "neck", 18: "cloth",
}
#: Which side wins when a curve separates two parts: the more specific
#: feature names the curve (an eye contour is "eye", not "skin").
CURVE_LABEL_PRIORITY = ("eye", "brow", "lip", "mouth", "nose", "eyeglasses", "ear", "earring",
                        "necklace", "hat", "hair", "neck", "cloth", "skin", "background")

BACKGROUND, SKIN, HAIR, NECK, CLOTH = 0, 1, 13, 17, 18
#: Long side of the parser's working copy (labels are coarse anyway).
WORK_SIDE = 160
#: Generic skin gamut in CIE Lab, for the first guess of the face.
SKIN_HUE_DEG = (15.0, 85.0)
SKIN_CHROMA = (8.0, 45.0)
SKIN_MIN_L = 15.0
#: Mahalanobis radius (in (a, b)) of the refined skin model.
SKIN_RADIUS = 3.0
#: Colour clusters of the frame (background model) and the scale that puts
#: their distance on the skin model's Mahalanobis scale.
BORDER_CLUSTERS = 4
BORDER_SCALE = 1.5
#: The neck is narrower than this fraction of the face width.
NECK_NARROWING = 0.7
#: GrabCut iterations for the person / background split.
GRABCUT_ITERATIONS = 4


def curve_label(ids) -> str:
    """The curve label of a set of CelebAMask-HQ ids (highest priority wins)."""
    names = {CURVE_LABEL_OF.get(int(i), "background") for i in np.atleast_1d(ids)}
    for name in CURVE_LABEL_PRIORITY:
        if name in names:
            return name
    return "background"


@lru_cache(maxsize=2)
def _detector(path: str):
    try:
        return cv2.FaceDetectorYN.create(path, "", (320, 320), 0.6, 0.3, 20)
    except cv2.error as exc:
        raise InputError(f"face detector {path!r} could not be loaded ({exc})") from None


def detect_face(image, model_path):
    """The most confident face of an image with YuNet, or None.

    Returns
    -------
    dict or None
        ``box`` (x, y, w, h) and ``landmarks`` (5×2: right eye, left eye,
        nose tip, right and left mouth corner) in pixels of ``image``.
    """
    path = Path(os.fspath(model_path)).expanduser()
    if not path.is_file():
        raise InputError(f"face detector model {str(path)!r} does not exist")
    det = _detector(str(path.resolve()))
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    scale = 640.0 / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    bgr = cv2.resize((img[:, :, ::-1] * 255).clip(0, 255).astype(np.uint8), size,
                     interpolation=cv2.INTER_AREA)
    det.setInputSize(size)
    _, faces = det.detect(bgr)
    if faces is None or len(faces) == 0:
        return None
    best = faces[np.argmax(faces[:, -1])]
    return {"box": best[:4] / scale, "landmarks": best[4:14].reshape(5, 2) / scale}


def _skin_candidates(lab):
    a, b = lab[:, :, 1], lab[:, :, 2]
    hue = np.degrees(np.arctan2(b, a))
    chroma = np.hypot(a, b)
    return ((hue >= SKIN_HUE_DEG[0]) & (hue <= SKIN_HUE_DEG[1]) & (chroma >= SKIN_CHROMA[0])
            & (chroma <= SKIN_CHROMA[1]) & (lab[:, :, 0] >= SKIN_MIN_L))


def _face_component(cand, prior):
    n, comp, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    score = np.bincount(comp.ravel(), weights=prior.ravel(), minlength=n)
    score[0] = 0
    best = int(np.argmax(score))
    return comp == best if score[best] > 0 else None


def coarse_parse(image, face_detector=None) -> np.ndarray:
    """A coarse CelebAMask-HQ label map of a portrait: skin, hair, background.

    The face is the skin-coloured blob nearest the image centre (or the
    YuNet box when ``face_detector`` is given); its own colour statistics
    then define skin.  GrabCut separates the person from the background;
    the non-skin part of the person above the chin is hair, below it cloth
    (found where the skin narrows into the neck).

    Parameters
    ----------
    image : (H, W, 3) float array
        RGB in [0, 1].
    face_detector : path, optional
        The YuNet ONNX model (``face_detection_yunet_*.onnx``), used through
        ``cv2.FaceDetectorYN`` to place the face; everything works without it.

    Returns
    -------
    (H, W) uint8
        Label ids 0 (background), 1 (skin: face, neck and any bare skin),
        13 (hair), 18 (cloth).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 2 or img.shape[1] < 2:
        raise InputError(f"image must be an H×W×3 RGB array, got shape {img.shape}")
    img = np.ascontiguousarray(img, dtype=np.float32)
    if not np.isfinite(img).all():
        raise InputError("image contains NaN or infinite values")
    h, w = img.shape[:2]
    scale = min(1.0, WORK_SIDE / max(h, w))
    size = (max(2, round(w * scale)), max(2, round(h * scale)))
    small = cv2.resize(img, size, interpolation=cv2.INTER_AREA) if scale < 1 else img.copy()
    sh, sw = small.shape[:2]
    lab = cv2.cvtColor(np.clip(small, 0, 1), cv2.COLOR_RGB2Lab)
    yy, xx = np.mgrid[0:sh, 0:sw].astype(np.float32)

    face = detect_face(img, face_detector) if face_detector is not None else None
    if face is not None:
        fx, fy, fw, fh = (np.asarray(face["box"], np.float64) * scale)
        cx, cy, rx, ry = fx + fw / 2, fy + fh / 2, fw / 2, fh / 2
    else:
        # Portraits put the face near the centre, slightly above it.
        cx, cy, rx, ry = sw / 2, sh * 0.4, sw * 0.2, sh * 0.22
    prior = np.exp(-0.5 * (((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2))

    # Background colours: the top strip and the upper side strips of the
    # frame (the bottom is usually the person's clothes).
    bg_model = _border_model(lab)
    d_bg = bg_model(lab)
    cand = _skin_candidates(lab)
    seed = _face_component(cand & (prior > 0.05), prior)
    if seed is None or seed.sum() < 0.002 * sh * sw:
        seed = prior > 0.6
    # Refined skin model: the seed's own Lab distribution (lightness loosely:
    # shading changes it).
    core = seed & (d_bg > np.median(d_bg[seed])) if seed.sum() > 50 else seed
    if core.sum() < 20:
        core = seed
    pix = lab[core].astype(np.float64)
    mean = np.median(pix, axis=0)
    cov = np.cov((pix - mean).T) + np.diag([9.0, 1.0, 1.0])
    cov[0, :] *= 2.0
    cov[:, 0] *= 2.0
    diff = lab - mean
    maha = np.sqrt(np.einsum("...i,ij,...j->...", diff, np.linalg.inv(cov), diff))
    skin = (maha < SKIN_RADIUS) & (maha < d_bg) & (lab[:, :, 0] >= SKIN_MIN_L)
    skin = cv2.morphologyEx(skin.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, comp = cv2.connectedComponents(skin, connectivity=8)
    keep = np.unique(comp[seed & (comp > 0)])
    skin = np.isin(comp, keep[keep > 0])
    # Holes of the face (eyes, brows, mouth) are face: fill them.
    skin = _fill_holes(skin)

    chin = _chin_row(skin, face, scale)
    person = _grabcut(small, skin, cx, cy, rx, ry)
    labels = np.full((sh, sw), BACKGROUND, np.uint8)
    below = yy > chin
    labels[person & ~skin & ~below] = HAIR
    labels[person & ~skin & below] = CLOTH
    labels[skin] = SKIN
    if (sh, sw) != (h, w):
        labels = _upsample_labels(labels, (h, w))
    return labels


def _chin_row(skin: np.ndarray, face, scale: float) -> float:
    """Row of the chin: below it the non-skin part of the person is cloth.

    With a detected face, just below its box.  Otherwise where the skin blob
    narrows into the neck: the first row, some way below the widest row of
    the face, whose skin is under NECK_NARROWING of the face width.  Without
    a clear neck, no row (everything non-skin on the person is hair).
    """
    sh = skin.shape[0]
    if face is not None:
        return float((face["box"][1] + face["box"][3] * 1.05) * scale)
    widths = cv2.GaussianBlur(skin.sum(axis=1).astype(np.float32).reshape(-1, 1), (1, 5), 0).ravel()
    rows = np.nonzero(widths > 0)[0]
    if len(rows) < 4:
        return float(sh)
    top = rows[0]
    upper = widths[:top + max(2, int(0.6 * (rows[-1] - top)))]
    widest = int(np.argmax(upper))
    face_w = float(upper[widest])
    start = widest + int(0.3 * face_w)
    narrow = np.nonzero(widths[start:] < NECK_NARROWING * face_w)[0]
    return float(start + narrow[0]) if len(narrow) else float(sh)


def _border_model(lab: np.ndarray):
    """Distance (Mahalanobis-like, Lab) to the nearest of a few frame colours."""
    sh, sw = lab.shape[:2]
    band = max(2, min(sh, sw) // 16)
    strips = [lab[:band].reshape(-1, 3), lab[:sh // 2, :band].reshape(-1, 3),
              lab[:sh // 2, -band:].reshape(-1, 3)]
    pix = np.vstack(strips).astype(np.float32)
    k = min(BORDER_CLUSTERS, len(pix))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    cv2.setRNGSeed(0)
    _, assign, centres = cv2.kmeans(pix, k, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    assign = assign.ravel()
    spreads = []
    for i in range(k):
        members = pix[assign == i]
        spreads.append(np.sqrt(((members - centres[i]) ** 2).sum(axis=1).mean() + 4.0)
                       if len(members) else 10.0)

    def distance(img):
        flat = img.reshape(-1, 3)
        d = np.min([np.linalg.norm(flat - c, axis=1) / s for c, s in zip(centres, spreads)],
                   axis=0)
        return d.reshape(img.shape[:2]) * BORDER_SCALE

    return distance


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    m = mask.astype(np.uint8)
    flood = np.pad(1 - m, 1, constant_values=1)
    ff = np.zeros((flood.shape[0] + 2, flood.shape[1] + 2), np.uint8)
    cv2.floodFill(flood, ff, (0, 0), 2)
    outside = flood[1:-1, 1:-1] == 2
    return ~outside


def _grabcut(small, skin, cx, cy, rx, ry) -> np.ndarray:
    sh, sw = small.shape[:2]
    bgr = (np.clip(small[:, :, ::-1], 0, 1) * 255).astype(np.uint8)
    mask = np.full((sh, sw), cv2.GC_PR_BGD, np.uint8)
    yy, xx = np.mgrid[0:sh, 0:sw]
    # Head and shoulders: an ellipse around the face, widened, and the
    # column below it to the bottom of the image.
    head = (((xx - cx) / (2.0 * rx)) ** 2 + ((yy - cy) / (1.7 * ry)) ** 2) < 1.0
    torso = (yy > cy) & (np.abs(xx - cx) < 3.0 * rx)
    mask[head | torso] = cv2.GC_PR_FGD
    mask[skin] = cv2.GC_FGD
    # The top corners are almost always background in a portrait.
    corner = max(2, sh // 12)
    mask[:corner, :corner] = cv2.GC_BGD
    mask[:corner, -corner:] = cv2.GC_BGD
    if not (mask == cv2.GC_PR_BGD).any() and not (mask == cv2.GC_BGD).any():
        return np.ones((sh, sw), bool)
    cv2.setRNGSeed(0)
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(bgr, mask, None, bgd, fgd, GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return head | torso | skin
    person = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
    # Keep the part connected to the face; specks elsewhere are background.
    n, comp = cv2.connectedComponents(person.astype(np.uint8), connectivity=8)
    keep = np.unique(comp[skin & (comp > 0)])
    if len(keep):
        person = np.isin(comp, keep)
    return _fill_holes(person)


def _upsample_labels(labels: np.ndarray, shape) -> np.ndarray:
    """Resize a label map with smooth boundaries: per-label bilinear votes."""
    h, w = shape
    ids = np.unique(labels)
    best = np.full((h, w), -1.0, np.float32)
    out = np.zeros((h, w), np.uint8)
    for i in ids:
        vote = cv2.resize((labels == i).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        better = vote > best
        out[better] = i
        best[better] = vote[better]
    return out
