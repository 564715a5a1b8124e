"""Face parsing: CelebAMask-HQ ids, the face locator and :func:`parse_face`.

The vectorizer labels each diffusion curve with the facial part it bounds
(``"hair"``, ``"eye"``, …) so that semantic edits can select curves.  Labels
come from a CelebAMask-HQ label map when the user gives one, else from
:func:`parse_face`: a face-parsing ONNX network when given, else the
built-in parser of :mod:`.face_parts` (no weights), placed by a face locator
(the optional YuNet ONNX detector, else OpenCV's bundled Haar cascade).
"""
from __future__ import annotations

import os
import warnings
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..io.images import read_image
from ..labels import NAMES

#: CelebAMask-HQ label id → name.
LABELS = dict(enumerate(NAMES))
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

#: Landmarks (YuNet's order: right eye, left eye, nose tip, right and left
#: mouth corner) as fractions of the square face box of OpenCV's Haar
#: frontal-face cascade: the mean over YuNet on 13 portraits (spread ≤ 0.026).
HAAR_LANDMARKS = np.array([[0.323, 0.391], [0.687, 0.392], [0.515, 0.613],
                           [0.337, 0.763], [0.661, 0.767]])
#: Long side the Haar cascade runs at, and its smallest face (fraction of it).
HAAR_SIDE, HAAR_MIN_FACE = 320, 0.12
#: The cascade first scans only for faces of at least HAAR_COARSE_FACE of the
#: long side (half the time: the small windows are most of the scan), and
#: keeps its face when it is at least HAAR_COARSE_MARGIN times that size;
#: else it scans from HAAR_MIN_FACE.  OpenCV groups windows transitively,
#: each with those at most 1.4× wider or narrower (eps 0.2): the skipped
#: windows could change such a face's box only through a chain of four or
#: more windows each similar to the next (1.4³ < 3).  On the 15 shared
#: portraits the box is the full scan's on all.
HAAR_COARSE_FACE, HAAR_COARSE_MARGIN = 0.2, 3.0
#: A face is a group of more than HAAR_NEIGHBOURS[0] windows, else of the second.
HAAR_NEIGHBOURS = (5, 3)
#: A face's eye band is at most this fraction as bright as its cheeks.
EYE_BAND_CONTRAST = 0.95
#: The face-parsing network: input side when the model leaves it open, and
#: the per-channel normalisation of RGB in [0, 1] (ImageNet's, as BiSeNet).
MODEL_SIDE = 512
MODEL_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
MODEL_STD = np.array([0.229, 0.224, 0.225], np.float32)
MODEL_CLASSES = 19
#: Last resort of the locator: a skin-coloured blob near the image centre
#: (generic skin gamut in CIE Lab), at least this fraction of the image.
SKIN_HUE_DEG = (15.0, 85.0)
SKIN_CHROMA = (8.0, 45.0)
SKIN_MIN_L = 15.0
SKIN_BLOB_MIN_AREA = 0.02
#: Landmarks as fractions of the face's bounding box (forehead to chin),
#: from the face frame of :mod:`.face_parts`.
BOX_LANDMARKS = np.array([[0.262, 0.413], [0.738, 0.413], [0.5, 0.61],
                          [0.395, 0.746], [0.605, 0.746]])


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



@lru_cache(maxsize=1)
def _haar_cascade():
    path = os.path.join(cv2.data.haarcascades, "haarcascade_frontalface_default.xml")
    cascade = cv2.CascadeClassifier(path)
    return None if cascade.empty() else cascade


def _haar_face(image):
    """The largest frontal face of OpenCV's bundled Haar cascade, or None."""
    cascade = _haar_cascade()
    if cascade is None:
        return None
    h, w = image.shape[:2]
    scale = min(1.0, HAAR_SIDE / max(h, w))
    scaled = np.clip(image, 0, 1)
    scaled *= 255    # in place: one full-size temporary fewer
    gray = cv2.cvtColor(scaled.astype(np.uint8), cv2.COLOR_RGB2GRAY)
    if scale < 1:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    side = max(12, int(HAAR_MIN_FACE * max(gray.shape)))
    coarse = int(HAAR_COARSE_FACE * max(gray.shape))
    face = _largest_with_eyes(cascade, gray, HAAR_NEIGHBOURS[0], coarse) if coarse > side else None
    if face is not None and face[2] < HAAR_COARSE_MARGIN * coarse:
        face = None                      # not large enough to be sure of: scan it all
    for neighbours in HAAR_NEIGHBOURS if face is None else ():
        face = _largest_with_eyes(cascade, gray, neighbours, side)
        if face is not None:
            break
    if face is None:
        return None
    fx, fy, fw, fh = face
    landmarks = np.array([fx, fy]) + HAAR_LANDMARKS * fw
    landmarks = _fit_to_eyes(landmarks, _haar_eyes(gray, fx, fy, fw))
    return {"box": np.array([fx, fy, fw, fh], np.float64) / scale, "landmarks": landmarks / scale}


def _largest_with_eyes(cascade, gray, neighbours, min_side):
    """The largest face box (x, y, w, h) of the cascade with ``neighbours``
    and ``min_side`` whose eye band is dark (:func:`_has_eyes`), or None."""
    faces = cascade.detectMultiScale(gray, 1.1, neighbours, minSize=(min_side, min_side))
    for fx, fy, fw, fh in sorted(faces, key=lambda f: -f[2] * f[3]):
        if _has_eyes(gray, fx, fy, fw):
            return fx, fy, fw, fh
    return None


@lru_cache(maxsize=1)
def _eye_cascade():
    cascade = cv2.CascadeClassifier(os.path.join(cv2.data.haarcascades, "haarcascade_eye.xml"))
    return None if cascade.empty() else cascade


def _haar_eyes(gray, x, y, side):
    """The two eye centres (image left first) the eye cascade finds in the
    upper face box, or None unless they look like a pair."""
    cascade = _eye_cascade()
    if cascade is None:
        return None
    top = gray[y:y + int(0.55 * side), x:x + side]
    eyes = cascade.detectMultiScale(top, 1.1, 3, minSize=(max(4, side // 10),) * 2)
    if len(eyes) < 2:
        return None
    centres = sorted((ex + ew / 2 + x, ey + eh / 2 + y) for ex, ey, ew, eh in eyes)
    left, right = np.array(centres[0]), np.array(centres[-1])
    gap = right - left
    if not (0.25 * side < gap[0] < 0.55 * side and abs(gap[1]) < 0.15 * side):
        return None
    return left, right


def _fit_to_eyes(landmarks, eyes):
    """Move template landmarks by the similarity that puts its eyes on ``eyes``."""
    if eyes is None:
        return landmarks
    src = landmarks[1] - landmarks[0]
    dst = eyes[1] - eyes[0]
    zs, zd = complex(*src), complex(*dst)
    rot = zd / zs
    rel = (landmarks[:, 0] - landmarks[0, 0]) + 1j * (landmarks[:, 1] - landmarks[0, 1])
    moved = rel * rot + complex(*eyes[0])
    return np.stack([moved.real, moved.imag], axis=1)


def _has_eyes(gray, x, y, side) -> bool:
    """Whether the eye band of a face box is darker than the cheeks below it
    (rejects the cascade's hits on plain blobs)."""
    def band(top, bottom):
        r0, r1 = int(y + top * side), max(int(y + bottom * side), int(y + top * side) + 1)
        return float(gray[r0:r1, int(x + 0.2 * side):int(x + 0.8 * side) + 1].mean())
    return band(0.34, 0.44) < EYE_BAND_CONTRAST * band(0.50, 0.60)


def _skin_blob_face(image):
    """A face guessed from the skin-coloured blob nearest the centre, or None."""
    h, w = image.shape[:2]
    scale = min(1.0, HAAR_SIDE / max(h, w))
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) \
        if scale < 1 else image
    lab = cv2.cvtColor(np.clip(small, 0, 1).astype(np.float32), cv2.COLOR_RGB2Lab)
    hue = np.degrees(np.arctan2(lab[:, :, 2], lab[:, :, 1]))
    chroma = np.hypot(lab[:, :, 1], lab[:, :, 2])
    cand = ((hue >= SKIN_HUE_DEG[0]) & (hue <= SKIN_HUE_DEG[1]) & (chroma >= SKIN_CHROMA[0])
            & (chroma <= SKIN_CHROMA[1]) & (lab[:, :, 0] >= SKIN_MIN_L))
    n, comp, stats, centroids = cv2.connectedComponentsWithStats(cand.astype(np.uint8), 8)
    sh, sw = cand.shape
    best, best_score = None, 0.0
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < SKIN_BLOB_MIN_AREA * sh * sw:
            continue
        off = np.hypot((centroids[i, 0] - sw / 2) / sw, (centroids[i, 1] - sh * 0.45) / sh)
        score = stats[i, cv2.CC_STAT_AREA] * np.exp(-8 * off ** 2)
        if score > best_score:
            best, best_score = i, score
    if best is None:
        return None
    x, y, bw, bh = stats[best, :4] / scale
    blob = cv2.resize((comp == best).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    return {"box": np.array([x, y, bw, bh], np.float64),
            "landmarks": np.array([x, y]) + BOX_LANDMARKS * np.array([bw, bh]),
            "blob": blob.astype(bool)}


def locate_face(image, detector=None):
    """The face of a portrait: its box and five landmarks, or None.

    Parameters
    ----------
    image : (H, W, 3) float array
        RGB in [0, 1].
    detector : path, optional
        YuNet ONNX model (``cv2.FaceDetectorYN``); without it, or when it
        finds nothing, OpenCV's bundled Haar frontal-face cascade, whose box
        places the landmarks by :data:`HAAR_LANDMARKS`; failing both, the
        skin-coloured blob nearest the centre (landmarks by
        :data:`BOX_LANDMARKS`, and ``blob``, its H×W mask).

    Returns
    -------
    dict or None
        ``box`` (x, y, w, h), ``landmarks`` (5×2 ``(x, y)``: right eye, left
        eye, nose tip, right and left mouth corner) in pixels of ``image``,
        and ``source`` (``"yunet"``, ``"haar"`` or ``"skin"``); None without
        a face.
    """
    if detector is not None:
        face = detect_face(image, detector)
        if face is not None:
            return dict(face, source="yunet")
    face = _haar_face(image)
    if face is not None:
        return dict(face, source="haar")
    face = _skin_blob_face(image)
    return None if face is None else dict(face, source="skin")


def parse_face(image, model=None, detector=None) -> np.ndarray:
    """CelebAMask-HQ label map of a portrait.

    Parameters
    ----------
    image : (H, W, 3) array or path
        RGB: float in [0, 1], uint8 or uint16, or an image file; anything
        :func:`pvgcl.io.images.read_image` takes (the vectorizer's inputs).
    model : path or onnxruntime.InferenceSession, optional
        A face-parsing network (BiSeNet-style), see :func:`run_parsing_model`.
        Without it, the built-in parser of :mod:`.face_parts` (no weights).
    detector : path, optional
        YuNet face-detector ONNX for the built-in parser (see
        :func:`locate_face`); everything works without it.

    Returns
    -------
    (H, W) uint8
        CelebAMask-HQ ids (:data:`LABELS`).  The built-in parser writes 0
        background, 1 skin, 2 nose, 4/5 eyes, 6/7 brows, 8/9 ears, 10
        mouth, 11/12 lips, 13 hair, 17 neck, 18 cloth.  Where only a skin-coloured blob
        stands for the face, 1 on the blob; where not even that, all 0 (with
        a warning).

    Raises
    ------
    InputError
        For a bad image, a missing detector file, or a model of the wrong
        shape (one message naming the shapes).
    """
    return parse_checked(read_image(image), model, detector)


def parse_checked(img, model=None, detector=None) -> np.ndarray:
    """:func:`parse_face` of an image :func:`~pvgcl.io.images.read_image`
    already returned (H×W×3 float32 in [0, 1]), not checked or copied again:
    the vectorizer reads its input once."""
    if model is not None:
        return _model_labels(model, img)
    face = locate_face(img, detector)
    if face is None:
        warnings.warn("no face found in the image: every pixel is labelled background",
                      stacklevel=2)
        return np.zeros(img.shape[:2], np.uint8)
    from .face_parts import fill_holes, parse_portrait
    if face["source"] == "skin":
        # No landmarks to anchor priors or parts on: the blob is the skin.
        return np.where(fill_holes(face["blob"]), 1, 0).astype(np.uint8)
    return parse_portrait(img, face["landmarks"])


def _session(model):
    if hasattr(model, "run") and hasattr(model, "get_inputs"):
        return model
    import onnxruntime as ort
    path = Path(os.fspath(model)).expanduser()
    if not path.is_file():
        raise InputError(f"face-parsing model {str(path)!r} does not exist")
    try:
        return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise InputError(f"face-parsing model {str(path)!r} could not be loaded ({exc})") from None


def _model_input_side(session) -> tuple:
    """``(H, W)`` the model takes; its fixed dims, else :data:`MODEL_SIDE`."""
    inputs, outputs = session.get_inputs(), session.get_outputs()
    shape = list(inputs[0].shape) if len(inputs) == 1 else None
    out = list(outputs[0].shape) if outputs else None
    fixed = lambda d: isinstance(d, int) and d > 0  # noqa: E731
    bad = (shape is None or len(shape) != 4 or (fixed(shape[1]) and shape[1] != 3)
           or out is None or len(out) != 4 or (fixed(out[1]) and out[1] != MODEL_CLASSES))
    if bad:
        raise InputError(
            f"face-parsing model must take one N×3×H×W image and return N×{MODEL_CLASSES}×H×W "
            f"class scores; it takes {[tuple(i.shape) for i in inputs]} and returns "
            f"{[tuple(o.shape) for o in outputs]}")
    return tuple(int(d) if fixed(d) else MODEL_SIDE for d in shape[2:])


def run_parsing_model(model, image) -> np.ndarray:
    """Label map of a BiSeNet-style face-parsing ONNX network.

    The contract: one input ``N×3×H×W`` float32, RGB in [0, 1] normalised by
    :data:`MODEL_MEAN` / :data:`MODEL_STD` (ImageNet's), the whole image
    resized to ``H×W`` (the model's fixed size, else 512×512); the first
    output ``N×19×H'×W'`` holds class scores (logits or probabilities) in
    CelebAMask-HQ id order (:data:`LABELS`), at any ``H'×W'``.  Scores are
    resized bilinearly to the image and the best class taken per pixel.

    Parameters
    ----------
    model : path or onnxruntime.InferenceSession
    image : (H, W, 3) array or path
        As :func:`parse_face` takes it.

    Returns
    -------
    (H, W) uint8

    Raises
    ------
    InputError
        If the model cannot be loaded or its input/output shapes differ
        from the contract.
    """
    return _model_labels(model, read_image(image))


def _model_labels(model, img) -> np.ndarray:
    """:func:`run_parsing_model` of an image already read (float32 RGB)."""
    session = _session(model)
    mh, mw = _model_input_side(session)
    x = cv2.resize(img, (mw, mh), interpolation=cv2.INTER_AREA)
    x = ((x - MODEL_MEAN) / MODEL_STD).transpose(2, 0, 1)[None].astype(np.float32)
    try:
        scores = session.run(None, {session.get_inputs()[0].name: x})[0]
    except Exception as exc:  # onnxruntime's own exception types
        raise InputError(f"face-parsing model failed on a 1×3×{mh}×{mw} input ({exc})") from None
    scores = np.asarray(scores)
    if scores.ndim != 4 or scores.shape[0] != 1 or scores.shape[1] != MODEL_CLASSES:
        raise InputError(f"face-parsing model returned scores of shape {scores.shape}; "
                         f"expected 1×{MODEL_CLASSES}×H×W")
    h, w = img.shape[:2]
    best = np.full((h, w), -np.inf, np.float32)
    labels = np.zeros((h, w), np.uint8)
    for cls in range(MODEL_CLASSES):
        s = cv2.resize(scores[0, cls].astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        better = s > best
        labels[better] = cls
        best[better] = s[better]
    return labels
