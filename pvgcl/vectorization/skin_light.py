"""The light-free skin and the light layers of a portrait (stage 5's inputs).

On the working grid of :mod:`.regions`: the light-free skin ``B``
(:func:`light_free`, a robust large-scale mean of the skin), the pixels that
are skin under some light (:func:`same_material`), the added white light of
each pixel (:func:`added_white`, the highlight layer, against the skin's
diffuse saturation, :func:`diffuse_saturation`) and the face's hull
(:func:`face_hull`); the bound on a highlight's amplitude
(:func:`bounded_amplitude`) and where shadows may lie
(:func:`shadow_support`).  Blurs wider than :data:`COARSE_BASE_SIGMA` pixels run
on a coarser grid (their result is smooth at that scale anyway).
"""
from __future__ import annotations

import cv2
import numpy as np

from ..filters import disk

#: Width σ of the light-free smoothing, as a fraction of √(support area).
BASE_SCALE = 0.3
#: The broader light-free skin that bounds the added white (:func:`added_white`).
BROAD_SCALE = 0.8
#: σ in coarse pixels of the light-free smoothing (it runs on a coarser grid).
COARSE_BASE_SIGMA = 4.0
#: Robust re-estimations of the light-free skin, each leaving out the
#: brightest and the darkest TRIM of the skin (the lights).
BASE_ITERATIONS = 3
TRIM = 0.15
#: Blob thresholds at least: highlights in colour units, shadows in
#: relative darkening.
MIN_CONTRAST = 0.02
#: Skin saturation below this (grey skin, or a grey photo) gives no added white.
MIN_SATURATION = 0.05
#: Skin material test (:func:`same_material`): largest chroma misfit (a
#: share of the skin's chroma) and the range of shading of the light-free skin.
CHROMA_TOLERANCE = 0.4
SHADING_RANGE = (0.5, 1.6)
#: Texture test of :func:`same_material`: Gaussian scale (working-grid pixels)
#: and the largest local luma deviation of skin; where that leaves less
#: than TEXTURED_SHARE of the support, the skin itself is textured (wrinkled,
#: grainy, a small photo) and the largest is TEXTURE_RATIO times its median.
TEXTURE_SCALE = 1.5
MAX_TEXTURE = 0.03
TEXTURED_SHARE = 0.25
TEXTURE_RATIO = 1.5
#: Parts of the support at least this share of its largest part make the face (:func:`face_hull`).
MAIN_PART = 0.2
#: A highlight's peak (luma) is at most this quantile, over its core (the
#: profile at least CORE_LEVEL), of the photo's own bound there divided by
#: the profile: the excess over the skin around it (the RING_QUANTILE of the
#: luma where the profile is within RING_LEVELS) and over the light-free
#: skin (a shine is no more than the photo shows above its skin), and
#: HEADROOM_SHARE of the headroom of the middle channel to white (doubling
#: it must not clip the skin).
BOUND_QUANTILE = 0.5
CORE_LEVEL = 0.6
RING_LEVELS = (0.02, 0.15)
RING_QUANTILE = 0.25
HEADROOM_SHARE = 0.5
#: Shadows keep off a band inside the face's outline (the jaw line, where
#: beard, stubble and the neck's edge are dark albedo, not shade) and
#: around the border between the face and the neck, this share of
#: √(support area) wide.
EDGE_BAND = 0.05
#: Luma weights (ITU-R BT.601).
LUMA = np.array([0.299, 0.587, 0.114], np.float32)


def blur(image, sigma):
    """A Gaussian blur of a 2-D float32 image; a wide one on a coarser grid
    (σ kept at :data:`COARSE_BASE_SIGMA` coarse pixels), interpolated back."""
    h, w = image.shape
    factor = max(1, int(sigma // COARSE_BASE_SIGMA))
    if factor == 1:
        return cv2.GaussianBlur(image, (0, 0), sigma)
    small = cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), sigma * small.shape[1] / w)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def normalized_blur(image, weight, sigma):
    """``G_σ * (w·I) / G_σ * w``: a Gaussian mean of ``image`` over the pixels
    ``weight`` keeps.  A wide σ is applied on a grid coarser by a factor that
    keeps it at :data:`COARSE_BASE_SIGMA` coarse pixels (the result is
    smooth at that scale anyway)."""
    h, w = weight.shape
    factor = max(1, int(sigma // COARSE_BASE_SIGMA))
    stack = np.concatenate([image * weight[..., None], weight[..., None]], axis=2)
    if factor > 1:
        small = (max(1, w // factor), max(1, h // factor))
        stack = cv2.resize(stack, small, interpolation=cv2.INTER_AREA)
    stack = cv2.GaussianBlur(stack, (0, 0), sigma * stack.shape[1] / w)
    if factor > 1:
        stack = cv2.resize(stack, (w, h), interpolation=cv2.INTER_LINEAR)
    return stack[..., :-1] / np.maximum(stack[..., -1:], 1e-6)


def light_free(image_w: np.ndarray, support: np.ndarray, scale: float = None) -> np.ndarray:
    """The light-free skin ``B`` of a working-grid image (step 1 of the module).

    Parameters
    ----------
    image_w : (h, w, 3) float32 in [0, 1]
    support : (h, w) bool, not empty

    Returns
    -------
    (h, w, 3) float32
        ``B`` (meaningful on and near the support).
    """
    sigma = max(2.0, (BASE_SCALE if scale is None else scale) * float(np.sqrt(support.sum())))
    luma = image_w @ LUMA
    weight = support.astype(np.float32)
    base = image_w
    for _ in range(BASE_ITERATIONS):
        base = normalized_blur(image_w, weight, sigma)
        resid = luma - base @ LUMA
        lo, hi = np.quantile(resid[support], [TRIM, 1.0 - TRIM])
        # the lights are the extremes: at most TRIM of the skin each way, and
        # nothing within MIN_CONTRAST of the estimate
        keep = (resid >= min(lo, -MIN_CONTRAST)) & (resid <= max(hi, MIN_CONTRAST))
        weight = (support & keep).astype(np.float32)
    return base.astype(np.float32)


def same_material(image_w: np.ndarray, base: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Support pixels whose colour is the light-free skin under some light.

    White light adds the same to every channel, so it leaves a colour's
    chroma ``I − mean(I)`` as it is; shading scales it.  A pixel is skin
    when its chroma is the light-free skin's, scaled by a factor in
    :data:`SHADING_RANGE`, within :data:`CHROMA_TOLERANCE` of the skin's
    chroma, and its luma is at least ``SHADING_RANGE[0]`` of the skin's.
    Eyes (grey sclera, dark iris), brows, lashes, lips and glasses frames
    on a coarse skin mask fail it; so do textured pixels (beard, stubble,
    hair strands: local luma deviation at the scale :data:`TEXTURE_SCALE`
    over :data:`MAX_TEXTURE`, or over :data:`TEXTURE_RATIO` times its median
    on a support that is mostly textured), since light on skin is smooth.

    Returns
    -------
    (h, w) bool
    """
    ci = image_w - image_w.mean(axis=2, keepdims=True)
    cb = base - base.mean(axis=2, keepdims=True)
    norm = np.maximum((cb * cb).sum(axis=2), 1e-6)
    ratio = (ci * cb).sum(axis=2) / norm
    misfit = np.sqrt(((ci - ratio[..., None] * cb) ** 2).sum(axis=2) / norm)
    luma = (image_w @ LUMA) / np.maximum(base @ LUMA, 1e-3)
    lo, hi = SHADING_RANGE
    y = image_w @ LUMA
    detail = y - cv2.GaussianBlur(y, (0, 0), TEXTURE_SCALE)
    texture = np.sqrt(cv2.GaussianBlur(detail * detail, (0, 0), TEXTURE_SCALE))
    smooth = texture <= MAX_TEXTURE
    if support.any() and smooth[support].mean() < TEXTURED_SHARE:
        smooth = texture <= TEXTURE_RATIO * float(np.median(texture[support]))
    return support & (misfit <= CHROMA_TOLERANCE) & (ratio >= lo) & (ratio <= hi) \
        & (luma >= lo) & smooth


def added_white(image_w: np.ndarray, broad: np.ndarray, support: np.ndarray) -> np.ndarray:
    """The white light added to each pixel of the skin (the highlight layer).

    Shading scales a colour, so it keeps its saturation ``|I − mean(I)| /
    mean(I)``; white light ``h`` adds to the mean and leaves the chroma
    ``I − mean(I)`` as it is.  With the skin's diffuse saturation ``S``
    (:func:`diffuse_saturation`), a pixel of chroma magnitude ``c`` has the
    diffuse brightness ``c / S`` and the added white ``h = mean(I) − c / S
    ≥ 0``: a bright forehead that is only shading has none, a shine has its
    own, and ``S`` being the unlit skin's, adding ``a·G`` to a pixel adds
    exactly ``a·G`` to its ``h``.  ``h`` is at most how much brighter the
    pixel is than the broad light-free skin ``broad`` (h, w, 3), so paler
    skin (less saturated but not brighter) carries none.

    Parameters
    ----------
    image_w : (h, w, 3) float32
    broad : (h, w, 3) float32
    support : (h, w) bool

    Returns
    -------
    (h, w) float32, zero off the support
    """
    chroma, mean = _chroma_and_mean(image_w)
    saturation = chroma / np.maximum(mean, 1e-3)
    white = mean - chroma / np.maximum(diffuse_saturation(saturation, support), MIN_SATURATION)
    # and no more than the pixel is brighter than the light-free skin: paler
    # skin (less saturated, not brighter) is not a highlight
    white = np.minimum(white, mean - broad.mean(axis=2))
    return np.where(support, np.clip(white, 0.0, None), 0.0).astype(np.float32)


def _chroma_and_mean(image):
    """``|I − mean(I)|`` and ``mean(I)`` per pixel of an (h, w, 3) image."""
    mean = image.mean(axis=2)
    return np.sqrt(((image - mean[..., None]) ** 2).sum(axis=2)), mean


def diffuse_saturation(sat, support):
    """The skin's saturation without its lights, (h, w) float32, from the
    per-pixel saturation ``sat = |I − mean(I)| / mean(I)`` (h, w).

    White light lowers a pixel's saturation and shading keeps it, so the
    unlit skin is the more saturated part: a local mean (the light-free
    smoothing's width, :data:`BASE_SCALE`) over the support, re-estimated
    :data:`BASE_ITERATIONS` times on the pixels at least as saturated as
    the estimate.  The light-free skin ``B`` itself would not do: it
    averages the lights in, and a broad shine lowers its saturation."""
    sigma = max(2.0, BASE_SCALE * float(np.sqrt(support.sum())))
    weight = support.astype(np.float32)
    for _ in range(BASE_ITERATIONS):
        est = normalized_blur(sat[..., None], weight, sigma)[..., 0]
        weight = (support & (sat >= est)).astype(np.float32)
    return normalized_blur(sat[..., None], weight, sigma)[..., 0]


def face_hull(mask: np.ndarray) -> np.ndarray:
    """The convex hull of the main parts of ``mask`` (uint8): a parser's skin
    has holes and bays where light, glasses or wrinkles confused it, and a
    face is nearly convex; :func:`same_material` then takes out what is not
    skin (eyes, brows, lips, hair, background)."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask.astype(np.uint8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    main = 1 + np.flatnonzero(areas >= MAIN_PART * areas.max())
    points = cv2.findNonZero(np.isin(lab, main).astype(np.uint8))
    hull = np.zeros(mask.shape, np.uint8)
    cv2.fillConvexPoly(hull, cv2.convexHull(points), 1)
    return hull


def bounded_amplitude(amplitude, m, bright, support):
    """A highlight's amplitude scaled down to what the photo shows.

    Its peak luma is at most the :data:`BOUND_QUANTILE`, over its core (the
    profile at least :data:`CORE_LEVEL`), of ``bound / m``, where ``bound``
    is the smallest of :data:`HEADROOM_SHARE` of the headroom, the luma
    above the light-free skin and the luma above the skin around the light
    (its :data:`RING_QUANTILE` where ``m`` is within :data:`RING_LEVELS`).

    Parameters
    ----------
    amplitude : (3,) float
        Peak change per channel, colour units.
    m : (h, w) float32
        The light's profile on its window, peak 1.
    bright : (h, w, 3) float32
        On the same window: the photo's luma, its middle channel's headroom
        to white, and its luma above the light-free skin.
    support : (h, w) bool

    Returns
    -------
    (3,) float
        ``amplitude`` times a factor in [0, 1].
    """
    core = (m >= CORE_LEVEL) & support
    ring = (m > RING_LEVELS[0]) & (m < RING_LEVELS[1]) & support
    if not core.any() or not ring.any():
        return amplitude
    excess = bright[..., 0] - float(np.quantile(bright[..., 0][ring], RING_QUANTILE))
    bound = np.minimum(np.minimum(excess, bright[..., 2]), HEADROOM_SHARE * bright[..., 1])
    limit = max(0.0, float(np.quantile(bound[core] / m[core], BOUND_QUANTILE)))
    luma = float(amplitude @ LUMA)
    return amplitude * min(1.0, limit / luma) if luma > 0 else amplitude


def bounded_shade(amplitude, m, base, support, limit):
    """A shadow's amplitude scaled down to a relative darkening of at most
    ``limit`` of the light-free skin ``base`` (h, w, 3) beneath its profile
    ``m`` (h, w, peak 1; mean over ``support``).

    Returns
    -------
    (3,) float
        ``amplitude`` times a factor in [0, 1].
    """
    w = m * support
    if float(w.sum()) <= 1e-9:
        return amplitude
    colour = np.einsum("ij,ijc->c", w, base) / float(w.sum())
    shade = -float(amplitude @ LUMA) / max(float(colour @ LUMA), 1e-3)
    return amplitude * min(1.0, limit / shade) if shade > 0 else amplitude


def shadow_support(support, labels_w, neck_id):
    """Where shadows may lie: the support less a band along its outline.

    The band (:data:`EDGE_BAND` of √(support area) wide) runs inside the
    face's outline (the outer contour of the support) and around the border
    of the neck with the rest of the face: there the dark is mostly albedo
    (beard and stubble along the jaw, the neck's edge), not shade.

    Parameters
    ----------
    support : (h, w) bool
    labels_w : (h, w) int or None
        CelebAMask-HQ labels on the same grid.
    neck_id : int
        The neck's label.

    Returns
    -------
    (h, w) bool
    """
    band = max(1, round(EDGE_BAND * float(np.sqrt(support.sum()))))
    filled = np.zeros(support.shape, np.uint8)
    contours, _ = cv2.findContours(support.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    inner = cv2.distanceTransform(filled, cv2.DIST_L2, 3) > band
    if labels_w is not None:
        neck = (labels_w == neck_id).astype(np.uint8)
        if neck.any() and not neck.all():
            grown = cv2.dilate(neck, disk(band)) > 0
            shrunk = cv2.erode(neck, disk(band)) > 0
            inner &= ~(grown & ~shrunk)
    return support & inner
