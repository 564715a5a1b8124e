"""The built-in face parser: landmark-anchored priors refined by GrabCut.

No weights.  A face locator gives five landmarks (eyes, nose tip, mouth
corners; :func:`pvgcl.vectorization.parsing.locate_face`).  They fix a face
frame: origin between the eyes, unit the interocular distance ``d``, ``U``
along the eye line and ``V`` down the face.  In that frame human faces are
alike (anthropometric proportions), so the frame carries geometric priors:

1. **Person vs background** — GrabCut seeded by the priors: the face core
   is certain person; a head ellipse (where hair can be) and the torso below
   the chin are probable person; the frame far from the head is certain
   background.  GrabCut learns both colour models (GMMs) from the image.
2. **Skin vs hair** on the person — a second GrabCut: the cheeks and the
   centre of the face are certain skin, the crown above the hairline is
   certain "not skin"; the rest of the face ellipse is probable skin.  Each
   image's own skin and hair colours decide, so red or blonde hair that is
   close to skin in a generic gamut is still split from the face.
3. **Parts** — skin inside the face outline (which ends at the jaw) is face,
   skin below the jaw is neck, skin beside the face at eye-to-mouth height
   is ear; the rest of the person is hair above the chin and, below it,
   hair or cloth by the nearer colour model.  Eyes, brows, nose and lips are
   ellipses and polygons placed by the landmarks on the face.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..labels import (BACKGROUND as BG, CLOTH, HAIR, L_BROW, L_EAR, L_EYE, L_LIP, MOUTH, NECK, NOSE,
                      R_BROW, R_EAR, R_EYE, SKIN, U_LIP)

#: Long side of the working copy: GrabCut's cost grows with the pixel count,
#: and at 192 px the parse scores within 0.007 IoU of 256 px (bench/parsing.py).
WORK_SIDE = 192
#: Face outline in the face frame: half-width, centre row, top row and the
#: chin row as ``CHIN_BASE + CHIN_PER_MOUTH · (mouth row)``; the lower half
#: is a superellipse of exponent ``JAW_EXPONENT`` (a jaw, not an egg).
FACE_HALF_WIDTH = 1.05
FACE_CENTRE_V = 0.15
FACE_TOP_V = -1.3
CHIN_BASE, CHIN_PER_MOUTH = 0.95, 0.88
JAW_EXPONENT = 2.4
#: The face outline shifts towards the nose by this fraction of the nose's
#: offset from the eye midline (a turned head).
YAW_SHIFT = 0.5
#: Where hair can be: an ellipse (centre row, half-width, half-height).
HEAD_CENTRE_V, HEAD_HALF_WIDTH, HEAD_HALF_HEIGHT = -0.4, 1.8, 2.0
#: Beyond this ellipse around the head (and above the shoulders), background.
#: Long hair falls beside the jaw and the neck, up to ~3 d from the face's
#: centre line: a tighter ellipse cuts it off.
FAR_HALF_WIDTH, FAR_HALF_HEIGHT = 3.0, 3.2
#: Row above which, on the person, pixels are certainly hair, not skin.
CROWN_V = -1.85
#: Mahalanobis distance (Lab) from the face's skin beyond which a pixel
#: beside the face seeds the hair model.
HAIR_SEED_DISTANCE = 3.25
#: Just above the hairline, a strip that is person (hair, or a bald scalp)
#: in any portrait: rows and half-width.
SCALP_V, SCALP_HALF_WIDTH = (-1.75, -1.45), 0.5
GRABCUT_ITERATIONS = 4
#: The person cut and the skin's coarse cut stop after an iteration that
#: moves at most this share of their pixels across the cut.  An iteration
#: costs 15-50 ms at the working size, and after a still one the rest move a
#: few pixels more (bench/parsing.py, the person cut: YuNet means unchanged,
#: Haar hair 0.814 → 0.813 and background 0.852 → 0.850, 0.03 s less per
#: parse; the skin cut: face IoU ±0.001, 0.01 s less).
STILL_SHARE = 0.005
#: GrabCut trimap values on the foreground side of the cut.
FOREGROUND = (cv2.GC_FGD, cv2.GC_PR_FGD)
#: The skin cut runs coarse to fine: its iterations on a copy smaller by this
#: factor, then FINE_ITERATIONS at the working size, from the coarse cut and
#: its colour models.  The first iterations from the priors alone are the
#: slow ones (weak colour models, long max-flows); at the working size they
#: start from nearly the answer.  Coarse to fine, the person cut's
#: hair-or-background decision flipped on 3 of the 18 bench/parsing.py runs
#: (background IoU 0.755 → 0.692 with YuNet): it runs coarse only
#: (:data:`PERSON_COARSE_FACTOR`).
SKIN_COARSE_FACTOR = 2.0
FINE_ITERATIONS = 1
#: The person cut runs on a copy smaller by this factor, without a fine
#: step (2.6× fewer pixels: 0.05 s less per parse).  Its smoothness term
#: then spans more of the head, so stray strands and background texture
#: flip less of the hair-or-background decision (bench/parsing.py, 9
#: portraits: YuNet hair 0.788 → 0.814, background 0.805 → 0.838; Haar
#: hair 0.814 → 0.834, background 0.851 → 0.883; face unchanged; two
#: portraits gain 0.1-0.3 hair IoU, one loses 0.05).
PERSON_COARSE_FACTOR = 1.6
#: Texture cue (:func:`texture_energy`): computed on a copy of this long
#: side, detail below a blur of this σ (px of that copy), a floor on the
#: local mean luminance; hair smoother than this share of the crown hair's
#: median, outside the face outline grown by the margin, is background
#: (its mask median-filtered over SMOOTH_HAIR_MEDIAN px of the working size).
TEXTURE_SIDE = 512
TEXTURE_SIGMA = 1.0
TEXTURE_FLOOR = 0.05
SMOOTH_HAIR_SHARE = 0.25
SMOOTH_HAIR_FACE_MARGIN = 1.15
SMOOTH_HAIR_MEDIAN = 7
#: Hair's border with the background (:func:`_refine_hair_border`): the band
#: of hair within BORDER_BAND px (working size) of the background, where a
#: pixel smoother than BORDER_SMOOTH_SHARE of the hair core's median texture
#: and BORDER_MARGIN times nearer (Mahalanobis) the nearby background's
#: colours than the core's is background; models need BORDER_MIN_PIXELS.
BORDER_BAND = 4
BORDER_SMOOTH_SHARE = 0.6
BORDER_MARGIN = 3.0
BORDER_MIN_PIXELS = 50
#: Added to a colour model's covariance (8-bit Lab units²): a floor on its
#: spread, so that a flat patch of colour is not infinitely narrow.
COLOUR_COV_FLOOR = (4.0, 1.0, 1.0)
#: Ears lie within this distance of the face's centre line.
EAR_OUTER_U = 1.4
#: Part shapes in the face frame (units of d).
EYE_HALF = (0.21, 0.08)
BROW_OFFSET, BROW_HALF = (0.02, -0.25), (0.38, 0.095)
LIP_DROP, LIP_HALF_HEIGHT = 0.06, 0.17
#: Inside the lips, teeth (bright, grey) and the dark mouth cavity: Lab
#: chroma and lightness bounds.  Teeth in a warm photo carry chroma too; they
#: are greyer than the skin: up to TEETH_SKIN_CHROMA of the face's median
#: chroma counts as grey (the shared maps' teeth: 0.36–0.57 of it).
TEETH_MAX_CHROMA, TEETH_MIN_L, CAVITY_MAX_L = 14.0, 55.0, 22.0
TEETH_SKIN_CHROMA = 0.7


class FaceFrame:
    """Face coordinates ``(U, V)`` of every pixel, from five landmarks.

    Parameters
    ----------
    landmarks : (5, 2) float array
        ``(x, y)`` pixels: right eye (image left), left eye, nose tip, right
        and left mouth corner (YuNet's order).
    shape : (int, int)
        ``(H, W)`` of the grid.
    """

    def __init__(self, landmarks, shape):
        lm = np.asarray(landmarks, np.float64)
        self.landmarks = lm
        self.eye_mid = (lm[0] + lm[1]) / 2
        axis = lm[1] - lm[0]
        self.d = max(float(np.linalg.norm(axis)), 1e-3)
        self.u = axis / self.d
        self.v = np.array([-self.u[1], self.u[0]])
        yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
        rel = np.stack([xx - self.eye_mid[0], yy - self.eye_mid[1]], axis=-1)
        self.U = rel @ self.u / self.d
        self.V = rel @ self.v / self.d
        mouth = (lm[3] + lm[4]) / 2
        self.mouth_v = max(0.7, float((mouth - self.eye_mid) @ self.v / self.d))
        self.mouth_u = float((mouth - self.eye_mid) @ self.u / self.d)
        self.centre_u = YAW_SHIFT * float((lm[2] - self.eye_mid) @ self.u / self.d)
        self.chin_v = CHIN_BASE + CHIN_PER_MOUTH * self.mouth_v
        self._radii: dict = {}

    def coords(self, point):
        """``(U, V)`` of one image point."""
        rel = np.asarray(point, np.float64) - self.eye_mid
        return float(rel @ self.u / self.d), float(rel @ self.v / self.d)

    def face_radius(self, scale=1.0):
        """Normalised radius of the face outline (< 1 inside), grown by ``scale``
        (computed once per scale; read-only)."""
        radius = self._radii.get(scale)
        if radius is None:
            radius = self._face_radius(scale)
            radius.setflags(write=False)
            self._radii[scale] = radius
        return radius

    def _face_radius(self, scale):
        du = np.abs(self.U - self.centre_u) / (FACE_HALF_WIDTH * scale)
        dv = self.V - FACE_CENTRE_V
        squared = du ** 2 + (dv / ((FACE_CENTRE_V - FACE_TOP_V) * scale)) ** 2
        # the jaw's superellipse (three powers per pixel) only below the centre row
        below = dv >= 0
        lower_height = (self.chin_v - FACE_CENTRE_V) * scale
        squared[below] = (du[below] ** JAW_EXPONENT + np.abs(dv[below] / lower_height)
                          ** JAW_EXPONENT) ** (2 / JAW_EXPONENT)
        return np.sqrt(squared)

    def ellipse(self, centre_uv, half_uv, rows=None):
        """Pixels inside an axis-aligned ellipse of the face frame."""
        cu, cv = centre_uv
        return ((self.U - cu) / half_uv[0]) ** 2 + ((self.V - cv) / half_uv[1]) ** 2 < 1.0


def parse_portrait(image, landmarks) -> np.ndarray:
    """CelebAMask-HQ label map of a portrait, from its face's landmarks.

    Parameters
    ----------
    image : (H, W, 3) float32 array
        RGB in [0, 1].
    landmarks : (5, 2) array
        Landmarks in pixels of ``image`` (see :class:`FaceFrame`).

    Returns
    -------
    (H, W) uint8
        Ids 0 background, 1 skin, 2 nose, 4/5 eyes, 6/7 brows, 8/9 ears,
        10 mouth, 11/12 lips, 13 hair, 17 neck, 18 cloth.
    """
    h, w = image.shape[:2]
    scale = min(1.0, WORK_SIDE / max(h, w))
    size = (max(2, round(w * scale)), max(2, round(h * scale)))
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA) if scale < 1 else image
    frame = FaceFrame(np.asarray(landmarks, np.float64) * scale, small.shape[:2])
    bgr = (np.clip(small[:, :, ::-1], 0, 1) * 255).astype(np.uint8)
    person = _person(bgr, frame)
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2Lab).astype(np.float64)   # 8-bit Lab, for colour models
    skin = _skin(bgr, lab, frame, person)
    labels = _assign_parts(small, frame, person, skin)
    energy = texture_energy(image, small.shape[:2])
    _drop_smooth_hair(labels, energy, frame)
    _refine_hair_border(labels, lab, energy)
    _draw_features(labels, small, frame)
    if (labels.shape[0], labels.shape[1]) != (h, w):
        labels = upsample_labels(labels, (h, w))
    return labels


def _grabcut(bgr, mask, coarse_factor=1.0, still_share=None, refine=True) -> np.ndarray:
    """Foreground of GrabCut from a trimap (cv2.GC_* values), deterministic.

    With ``coarse_factor > 1``, the cut runs first on a copy smaller by that
    factor; with ``refine`` it is then refined at the full size from the
    coarse cut and its colour models (:data:`SKIN_COARSE_FACTOR`), else its
    foreground is enlarged back, the trimap's fixed pixels keeping their side
    (:data:`PERSON_COARSE_FACTOR`).  With ``still_share``, the cut that
    starts from the trimap stops early (:func:`_iterate_until_still`).
    """
    fixed_bg, fixed_fg = mask == cv2.GC_BGD, mask == cv2.GC_FGD
    if not (fixed_bg | (mask == cv2.GC_PR_BGD)).any():
        return np.ones(mask.shape, bool)
    if not (fixed_fg | (mask == cv2.GC_PR_FGD)).any():
        return np.zeros(mask.shape, bool)
    h, w = mask.shape
    size = (max(2, round(w / coarse_factor)), max(2, round(h / coarse_factor)))
    if coarse_factor <= 1 or min(size) < 8:
        return _cut(bgr, mask, GRABCUT_ITERATIONS, still_share=still_share)
    coarse = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    small = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
    if not refine:
        fg = _enlarged(_cut(small, coarse, GRABCUT_ITERATIONS, still_share=still_share), (w, h))
        fg[fixed_bg], fg[fixed_fg] = False, True
        return fg
    cut = _cut(small, coarse, GRABCUT_ITERATIONS, models=True, still_share=still_share)
    if cut is None:
        return _cut(bgr, mask, GRABCUT_ITERATIONS)
    coarse_fg, models = cut
    up = _enlarged(coarse_fg, (w, h))
    start = np.where(up, cv2.GC_PR_FGD, cv2.GC_PR_BGD).astype(np.uint8)
    start[fixed_bg], start[fixed_fg] = cv2.GC_BGD, cv2.GC_FGD
    if up.all() or not up.any():   # one class left: nothing to refine
        return np.isin(start, FOREGROUND)
    return _cut(bgr, start, FINE_ITERATIONS, start_models=models)


def _enlarged(foreground, size) -> np.ndarray:
    """A coarse foreground (bool) at ``size`` (w, h), bilinearly."""
    return cv2.resize(foreground.astype(np.float32), size, interpolation=cv2.INTER_LINEAR) > 0.5


def _cut(bgr, mask, iterations, models=False, start_models=None, still_share=None):
    """One ``cv2.grabCut`` from a trimap: the foreground (and, with ``models``,
    the colour models), or the trimap's own when OpenCV refuses it (None
    with ``models``).  ``start_models`` continues from earlier models;
    ``still_share`` stops early (:func:`_iterate_until_still`)."""
    cv2.setRNGSeed(0)
    work = mask.copy()
    if start_models is None:
        bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
        mode = cv2.GC_INIT_WITH_MASK
    else:
        bgd, fgd = (m.copy() for m in start_models)
        mode = cv2.GC_EVAL
    try:
        if still_share is None:
            cv2.grabCut(bgr, work, None, bgd, fgd, iterations, mode)
        else:
            _iterate_until_still(bgr, work, (bgd, fgd), iterations, mode, still_share)
    except cv2.error:
        return None if models else np.isin(mask, FOREGROUND)
    fg = np.isin(work, FOREGROUND)
    return (fg, (bgd, fgd)) if models else fg


def _iterate_until_still(bgr, work, models, iterations, mode, still_share) -> int:
    """Up to ``iterations`` GrabCut iterations on the trimap ``work`` (in
    place), one call each, until one moves at most ``still_share`` of the
    pixels across the cut; returns how many ran.

    The first call runs in ``mode``, the others continue in ``GC_EVAL``
    with the colour models (``models``, updated in place): all of them run
    are the same cut as one call of that many iterations.
    """
    limit = still_share * work.size
    before = None
    for done in range(1, iterations + 1):
        cv2.grabCut(bgr, work, None, *models, 1, mode if done == 1 else cv2.GC_EVAL)
        after = np.isin(work, FOREGROUND)
        if before is not None and np.count_nonzero(after != before) <= limit:
            break
        before = after
    return done


def _person(bgr, frame: FaceFrame) -> np.ndarray:
    U, V = frame.U - frame.centre_u, frame.V
    head = ((U / HEAD_HALF_WIDTH) ** 2 + ((V - HEAD_CENTRE_V) / HEAD_HALF_HEIGHT) ** 2) < 1
    far = ((U / FAR_HALF_WIDTH) ** 2 + ((V - HEAD_CENTRE_V) / FAR_HALF_HEIGHT) ** 2) > 1
    torso = (V > frame.chin_v - 0.3) & (np.abs(U) < 1.1 + 1.2 * np.maximum(V - frame.chin_v, 0))
    falling = (V > HEAD_CENTRE_V) & (np.abs(U) < HEAD_HALF_WIDTH * 0.9)
    mask = np.full(V.shape, cv2.GC_PR_BGD, np.uint8)
    mask[head | torso | falling] = cv2.GC_PR_FGD
    mask[far & (V < frame.chin_v)] = cv2.GC_BGD
    mask[frame.face_radius(0.8) < 1] = cv2.GC_FGD
    mask[(V > SCALP_V[0]) & (V < SCALP_V[1]) & (np.abs(U) < SCALP_HALF_WIDTH)] = cv2.GC_FGD
    person = _grabcut(bgr, mask, PERSON_COARSE_FACTOR, still_share=STILL_SHARE,
                      refine=False)
    return _component_with(person, frame.face_radius(0.5) < 1)


def _skin(bgr, lab, frame: FaceFrame, person) -> np.ndarray:
    U, V = frame.U - frame.centre_u, frame.V
    r = frame.face_radius()
    mask = np.full(V.shape, cv2.GC_PR_BGD, np.uint8)
    mask[(r < 1.0) | ((V > frame.chin_v - 0.2) & (np.abs(U) < 0.7))] = cv2.GC_PR_FGD
    cheeks = (V > 0.25) & (V < 0.85 * frame.mouth_v) & (np.abs(U) > 0.2) & (np.abs(U) < 0.7)
    centre = (V > -0.7) & (V < frame.mouth_v + 0.2) & (np.abs(U) < 0.55)
    seeds = (cheeks | centre) & (r < 0.85)
    mask[seeds] = cv2.GC_FGD
    # Hair seeds: person around the face, above the mouth, unlike this
    # face's skin; they teach GrabCut the hair colour even when it is near a
    # generic skin colour (blonde, red).
    unlike = _skin_distance(lab, seeds) > HAIR_SEED_DISTANCE
    around = (r > 1.12) & (V < 0.5 * frame.mouth_v) & (np.abs(U) < HEAD_HALF_WIDTH)
    mask[(V < CROWN_V) | ~person | (person & around & unlike)] = cv2.GC_BGD
    return _grabcut(bgr, mask, SKIN_COARSE_FACTOR, still_share=STILL_SHARE) & person


def _skin_distance(lab, seeds) -> np.ndarray:
    """Mahalanobis distance (float64 8-bit Lab image) to the colours of the skin seeds."""
    if seeds.sum() < 10:
        return np.zeros(lab.shape[:2])
    return _colour_distance(lab, _colour_model(lab, seeds))


def _colour_model(lab, where) -> tuple:
    """Median and inverse covariance (plus :data:`COLOUR_COV_FLOOR`) of the
    colours of ``where`` in a float64 8-bit Lab image."""
    pix = lab[where]
    centre = np.median(pix, axis=0)
    cov = np.cov((pix - centre).T) + np.diag(COLOUR_COV_FLOOR)
    return centre, np.linalg.inv(cov)


def _colour_distance(lab, model) -> np.ndarray:
    """Mahalanobis distance of every pixel of ``lab`` to a :func:`_colour_model`."""
    centre, inverse = model
    diff = lab - centre
    return np.sqrt(np.einsum("...i,ij,...j->...", diff, inverse, diff))


def _assign_parts(small, frame: FaceFrame, person, skin) -> np.ndarray:
    U, V = frame.U - frame.centre_u, frame.V
    r = frame.face_radius()
    labels = np.full(V.shape, BG, np.uint8)
    labels[person] = HAIR
    below = V > frame.chin_v - 0.1
    # Skin on the face outline is face; the lower face is face whatever its
    # colour (beards are skin in CelebAMask-HQ), unless background.
    face = (skin & (r < 1.08)) | (person & (r < 0.9) & (V > 0.3))
    face = fill_holes(_component_with(face, r < 0.5))
    labels[skin & ~face] = SKIN
    ear_zone = ((np.abs(U) > 0.8) & (np.abs(U) < EAR_OUTER_U) & (V > -0.3)
                & (V < frame.mouth_v) & ~face)
    labels[skin & ear_zone & (U < 0)] = R_EAR
    labels[skin & ear_zone & (U > 0)] = L_EAR
    labels[skin & ~face & ~ear_zone & (V > frame.mouth_v)] = NECK
    labels[face] = SKIN
    rest = person & ~skin & ~face & below
    if rest.any():
        # Below the chin, long hair falls beside the neck: hair-coloured
        # (nearer the crown's colour than the clothes') and under the head.
        hair_like = _nearer_to(small, rest, (labels == HAIR) & (V < 0),
                               rest & (np.abs(U) < 1.0) & (V > frame.chin_v + 0.6))
        labels[rest & ~(hair_like & (np.abs(U) < HEAD_HALF_WIDTH))] = CLOTH
        # Hair below the chin falls from the head: a hair-coloured patch that
        # the hair above the eyes does not join (a dark collar or top, a tie)
        # is clothing.
        hair = labels == HAIR
        _, comp = cv2.connectedComponents(hair.astype(np.uint8), connectivity=8)
        from_head = np.unique(comp[hair & (V < 0)])
        labels[hair & below & ~np.isin(comp, from_head[from_head > 0])] = CLOTH
    return labels


def texture_energy(image, shape) -> np.ndarray:
    """Fine-scale contrast of ``image`` (RGB, [0, 1]) at ``shape``: the local
    RMS of its luminance minus a blur of :data:`TEXTURE_SIGMA`, over the
    local mean luminance.  Strands make hair textured; an out-of-focus
    background is smooth at any brightness."""
    h, w = image.shape[:2]
    scale = min(1.0, TEXTURE_SIDE / max(h, w))
    if scale < 1:
        image = cv2.resize(image, (max(2, round(w * scale)), max(2, round(h * scale))),
                           interpolation=cv2.INTER_AREA)
    y = cv2.cvtColor(np.clip(image, 0, 1).astype(np.float32), cv2.COLOR_RGB2GRAY)
    sigma = TEXTURE_SIGMA * max(image.shape[:2]) / TEXTURE_SIDE
    mean = cv2.GaussianBlur(y, (0, 0), sigma)
    detail = y - mean
    rms = np.sqrt(cv2.GaussianBlur(detail * detail, (0, 0), 4 * sigma))
    contrast = rms / (cv2.GaussianBlur(y, (0, 0), 4 * sigma) + TEXTURE_FLOOR)
    return cv2.resize(contrast, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)


def _drop_smooth_hair(labels, energy, frame: FaceFrame) -> None:
    """Hair away from the face that is far smoother than the crown's hair
    (a blurred wall or glow GrabCut took for hair by its colour) and joins
    the background becomes background."""
    hair = labels == HAIR
    crown = hair & (frame.V < CROWN_V + 0.6) & (np.abs(frame.U - frame.centre_u) < 1.0)
    if crown.sum() < 10:
        return
    smooth = hair & (energy < SMOOTH_HAIR_SHARE * float(np.median(energy[crown])))
    smooth &= frame.face_radius(SMOOTH_HAIR_FACE_MARGIN) > 1
    # A median, not an opening: whole blobs of wall, no speckle of single pixels
    smooth = cv2.medianBlur(smooth.astype(np.uint8), SMOOTH_HAIR_MEDIAN).astype(bool) & hair
    if not smooth.any():
        return
    outside = np.pad(labels == BG, 1, constant_values=True)    # beyond the frame is background
    beside = cv2.dilate(outside.astype(np.uint8), np.ones((3, 3), np.uint8))[1:-1, 1:-1] > 0
    _, comp = cv2.connectedComponents(smooth.astype(np.uint8), connectivity=8)
    joined = np.unique(comp[beside & smooth])
    labels[np.isin(comp, joined[joined > 0])] = BG


def _refine_hair_border(labels, lab, energy) -> None:
    """Wall left inside the hair's border becomes background.

    GrabCut's smoothness term at the working size can carry the hair label a
    few pixels into a plain wall beside it; the curves that follow the
    hair's real outline then take "hair" on their wall side, and a hair
    colour edit spreads into the wall.  In the band of hair along the
    background, a pixel that is smooth (a wall has no strands) and far
    nearer the colours of the background beside the hair than those of the
    hair's core is background (:data:`BORDER_BAND` and the others);
    ``lab`` is the working-size image in float64 8-bit Lab.
    """
    hair, background = labels == HAIR, labels == BG
    kernel = np.ones((3, 3), np.uint8)

    def within(mask, steps):
        return cv2.dilate(mask.astype(np.uint8), kernel, iterations=steps) > 0

    band = hair & within(background, BORDER_BAND)
    core = hair & ~within(background, 2 * BORDER_BAND)
    beside = background & within(hair, 2 * BORDER_BAND)
    if min(core.sum(), beside.sum()) < BORDER_MIN_PIXELS or not band.any():
        return
    smooth = energy < BORDER_SMOOTH_SHARE * float(np.median(energy[core]))
    wall = band & smooth & (BORDER_MARGIN * _colour_distance(lab, _colour_model(lab, beside))
                            < _colour_distance(lab, _colour_model(lab, core)))
    labels[wall] = BG


def _nearer_to(image, where, first, second) -> np.ndarray:
    """Pixels of ``where`` whose Lab colour is nearer the mean of ``first``."""
    if first.sum() < 10 or second.sum() < 10:
        return np.ones(where.shape, bool)
    lab = cv2.cvtColor(np.clip(image, 0, 1).astype(np.float32), cv2.COLOR_RGB2Lab)
    m1, m2 = np.median(lab[first], axis=0), np.median(lab[second], axis=0)
    d1 = np.linalg.norm(lab - m1, axis=-1)
    d2 = np.linalg.norm(lab - m2, axis=-1)
    near = cv2.GaussianBlur((d1 < d2).astype(np.float32), (0, 0), 1.5) > 0.5
    return near & where


def _draw_features(labels, small, frame: FaceFrame) -> None:
    """Eyes, brows, nose and lips, placed by the landmarks, on the face only."""
    face = labels == SKIN
    lm = [frame.coords(p) for p in frame.landmarks]
    parts = []
    for (eu, ev), eye_id, brow_id, side in ((lm[0], R_EYE, R_BROW, -1), (lm[1], L_EYE, L_BROW, 1)):
        parts.append((brow_id, frame.ellipse((eu + side * BROW_OFFSET[0], ev + BROW_OFFSET[1]),
                                             BROW_HALF)))
        parts.append((eye_id, frame.ellipse((eu, ev), EYE_HALF)))
    nu, nv = lm[2]
    top_v, bottom_v = 0.5 * (lm[0][1] + lm[1][1]), nv + 0.22
    t = np.clip((frame.V - top_v) / max(bottom_v - top_v, 1e-3), 0, 1)
    nose = ((frame.V > top_v) & (frame.V < bottom_v)
            & (np.abs(frame.U - (frame.centre_u * 0.3 + nu * (0.3 + 0.7 * t))) < 0.1 + 0.2 * t))
    parts.append((NOSE, nose))
    (ru, rv), (lu, lv) = lm[3], lm[4]
    mouth_c = ((ru + lu) / 2, (rv + lv) / 2 + LIP_DROP)
    half_w = max(abs(lu - ru) / 2 + 0.04, 0.2)
    lips = frame.ellipse(mouth_c, (half_w, LIP_HALF_HEIGHT))
    line_v = rv + (lv - rv) * (frame.U - ru) / (lu - ru if abs(lu - ru) > 1e-3 else 1e-3)
    parts.append((U_LIP, lips & (frame.V < line_v)))
    parts.append((L_LIP, lips & (frame.V >= line_v)))
    lab = cv2.cvtColor(np.clip(small, 0, 1).astype(np.float32), cv2.COLOR_RGB2Lab)
    chroma = np.hypot(lab[:, :, 1], lab[:, :, 2])
    inner = frame.ellipse(mouth_c, (half_w * 0.8, LIP_HALF_HEIGHT * 1.2))
    grey = TEETH_MAX_CHROMA
    if face.any():
        grey = max(grey, TEETH_SKIN_CHROMA * float(np.median(chroma[face])))
    mouth = inner & (((chroma < grey) & (lab[:, :, 0] > TEETH_MIN_L))
                     | (lab[:, :, 0] < CAVITY_MAX_L))
    mouth = cv2.morphologyEx(mouth.astype(np.uint8), cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    parts.append((MOUTH, mouth.astype(bool)))
    for part_id, region in parts:
        labels[region & face] = part_id


def _component_with(mask, anchor) -> np.ndarray:
    """The connected parts of ``mask`` that touch ``anchor``."""
    n, comp = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    keep = np.unique(comp[anchor & (comp > 0)])
    return np.isin(comp, keep) if len(keep) else mask.astype(bool)


def fill_holes(mask: np.ndarray) -> np.ndarray:
    flood = np.pad(1 - mask.astype(np.uint8), 1, constant_values=1)
    ff = np.zeros((flood.shape[0] + 2, flood.shape[1] + 2), np.uint8)
    cv2.floodFill(flood, ff, (0, 0), 2)
    return flood[1:-1, 1:-1] != 2


def upsample_labels(labels: np.ndarray, shape) -> np.ndarray:
    """Resize a label map with smooth boundaries: per-label bilinear votes."""
    h, w = shape
    best = np.full((h, w), -1.0, np.float32)
    out = np.zeros((h, w), np.uint8)
    for i in np.unique(labels):
        vote = cv2.resize((labels == i).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        # masked copies, not boolean-index scatters (several times slower at 1 Mpx)
        np.copyto(out, i, where=vote > best)
        np.maximum(best, vote, out=best)
    return out
