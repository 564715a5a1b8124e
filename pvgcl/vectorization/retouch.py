"""Stage 1 of the vectorizer: automatic skin retouching (``I_r``).

The paper takes ``I_r`` from a professional retouch (FFHQR) or from an
automatic retoucher (Section 3.2, "Preprocessing"): skin evened out,
imperfections and oily glare removed, everything else left alone.  This
module is a self-contained, model-free version of that:

1. **Skin mask** (:func:`skin_mask`) from a face-parsing map when one is
   given, else from an adaptive colour model.  Soft-edged, and kept clear of
   eyes, brows, lips and mouth so they stay sharp.
2. **Shine removal**: the white excess of each pixel over the *local* skin
   colour (a normalised average inside the mask, with glare left out of it)
   is reduced where the pixel is also brighter than that level
   (:func:`_shine`).  Removing it restores the surrounding chroma.  (Shen &
   Zheng's image-wide clusters split a face into patches of different
   ratios; subtracting their achromatic term left grey blotches.)
3. **Blemish removal**: small dark (and bright) spots are found as the
   difference between the luminance and its morphological closing (opening)
   -- exactly the structures smaller than the structuring element -- and
   filled from their surroundings by normalised Gaussian convolution.
4. **Frequency separation of the luminance**: a grey (luma-guided) guided
   filter gives an edge-preserving low layer, so contours, nostrils and lash
   lines carry no detail to attenuate; blotchy mid frequencies of the
   detail are attenuated, fine texture (pores) is kept in part so skin does
   not look plastic.  **Colour** is handled apart: the chromaticity
   ``rgb / luma`` is pulled part-way to its average over the skin (evens
   redness), and the new luminance multiplies it back -- no desaturation.

All sizes are in *face units*: pixels scaled by the face size estimated from
the skin mask (a 1024² aligned portrait has a unit of about 2 px), so the
result does not depend on resolution.

Speed (the pipeline's budget is ~0.3 s for this stage at 1024² on two CPU
cores): only the mask's bounding box is retouched; the smooth layers (the
guided filter's low layer, the blemish fill, the shine map, the chroma average) are
computed on reduced copies and enlarged; the blemish morphology runs on 8-bit
luminance; and the colour model avoids BLAS, einsum and scipy.ndimage (see
the helpers' notes).  Against the straightforward full-resolution version
the output differs by about 0.001 on average inside the skin.
"""
from __future__ import annotations

import functools

import cv2
import numpy as np

from ..channels import repeat_plane
from ..errors import InputError
from ..filters import disk
from ..io.images import read_image, read_label_map
from ..labels import FEATURES, SKIN_PARTS, parts_mask

# -- parsing labels (CelebAMask-HQ) -----------------------------------------
#: Labels retouched as skin: skin, nose, left/right ear, neck.
SKIN_LABELS = SKIN_PARTS
#: Labels that must stay sharp and untouched: eyeglasses, eyes, brows,
#: mouth, lips.
FEATURE_LABELS = FEATURES

# -- retouching strengths ----------------------------------------------------
#: Fraction of the specular component removed inside the skin.
SHINE_REMOVAL = 0.8
#: Scale (face units) of the local skin colour and level glare is measured
#: against, and of the pre-smoothing of the pixels (sensor noise is not glare).
SHINE_SCALE = 10.0
SHINE_DETAIL = 1.0
#: White excess up to which glare is fully removed (none beyond twice it).
SHINE_MAX = 0.35
#: White excess at which a pixel's weight in the reference level falls by e.
SHINE_EXCLUDE = 0.05
#: Distance (face units) from the mask's edge over which de-shining fades in.
SHINE_FADE = 10.0
#: White excess left in place (a little sheen keeps skin alive).
SHINE_FLOOR = 0.01
#: Skin whose channel range is below this is treated as grey (no glare test);
#: the test is fully on at twice this.
SHINE_MIN_CHROMA = 0.03
#: Luminance contrast above which a small spot counts as a blemish.
BLEMISH_CONTRAST = 0.03
#: Largest blemish radius, in face units.
BLEMISH_RADIUS = 5.0
#: Least fraction of its bounding square a blemish fills (a disc fills 0.79,
#: a diagonal line far less).
BLEMISH_FILL = 0.3
#: Guided-filter radius (face units) and regularisation (contrast²) of the
#: low-frequency layer: variations below ~0.03 are smoothed, edges kept.
SMOOTH_RADIUS = 6.0
SMOOTH_EPS = 0.03 ** 2
#: Gaussian σ (face units) separating fine texture from mid frequencies.
TEXTURE_SIGMA = 1.0
#: How much of the mid frequencies (blotches) and of the fine texture survive.
MID_KEEP = 0.5
TEXTURE_KEEP = 0.7
#: Chromaticity evening: fraction kept of the skin's chroma variations around
#: their normalised average of this scale (face units).
CHROMA_KEEP = 0.6
CHROMA_SIGMA = 4.0
#: Least σ (pixels) of the chroma average on its reduced copy.
CHROMA_MIN_STEP = 2.0
#: Luma floor when dividing out the chromaticity.
CHROMA_MIN_LUMA = 0.02
#: A wide blur is run on an image reduced so that σ spans this many pixels.
BROAD_BLUR_STEP = 4.0
#: Soft-mask values below this are set to 0 (no imperceptible retouching).
MASK_CUTOFF = 1e-3
#: Face size (√ skin area, px) that corresponds to one face unit = 1 px.
UNIT_FACE_SIZE = 256.0

# -- speed: reduced-resolution layers and the working window ---------------
#: Reduction factors tried for the smooth layers (largest that fits first).
REDUCTIONS = (1, 2, 4)
#: Smallest guided-filter radius (pixels) at which its coefficients are
#: computed; a 1024² portrait (r ≈ 13 px) gets them at 1/4 resolution.
GUIDED_MIN_RADIUS = 3
#: Margin (face units) around the mask's bounding box inside which the
#: retouch is computed: the widest support used, the blemish fill's Gaussian
#: (σ = BLEMISH_RADIUS, truncated by OpenCV at 4σ).
SUPPORT_MARGIN = 4.0 * BLEMISH_RADIUS + 2.0

_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


@functools.lru_cache(maxsize=None)
def _disk_rectangles(radius: float):
    """:func:`pvgcl.filters.disk` as the union of centred rectangles, one per distinct row
    width: (width, height) pairs.

    Dilation (erosion) by a union is the maximum (minimum) of the dilations
    (erosions) by its parts, and OpenCV's rectangular morphology is separable
    and much faster than its general-kernel path: same result, ~2× sooner.
    """
    widths = disk(radius).sum(axis=1)
    rectangles = []
    for width in sorted(set(widths.tolist())):
        rows = np.flatnonzero(widths >= width)
        rectangles.append((int(width), int(rows[-1] - rows[0] + 1)))
    return tuple(rectangles)


def _disk_morph(image: np.ndarray, radius: float, dilate: bool) -> np.ndarray:
    """Dilation or erosion by :func:`pvgcl.filters.disk`, bit-identical to ``cv2.dilate`` /
    ``cv2.erode`` with that element (see :func:`_disk_rectangles`)."""
    step, combine = (cv2.dilate, cv2.max) if dilate else (cv2.erode, cv2.min)
    out = None
    for width, height in _disk_rectangles(radius):
        part = step(image, cv2.getStructuringElement(cv2.MORPH_RECT, (width, height)))
        out = part if out is None else combine(out, part)
    return out


def _face_unit(hard_mask: np.ndarray) -> float:
    """Pixels per face unit, from the skin area (at least 1)."""
    area = float(np.count_nonzero(hard_mask))
    return max(1.0, np.sqrt(area) / UNIT_FACE_SIZE)


def _soften(hard: np.ndarray, unit: float) -> np.ndarray:
    """Erode then blur, so the soft mask falls to ~0 at the hard boundary."""
    margin = 2.0 * unit
    inner = cv2.erode(hard.astype(np.uint8), disk(margin)).astype(np.float32)
    soft = cv2.GaussianBlur(inner, (0, 0), margin / 2.0)
    # Gaussian tails never reach 0: cut them so pixels outside the skin (and
    # the protected features) stay bit-identical to the input.
    soft[~hard | (soft < MASK_CUTOFF)] = 0.0
    return np.clip(soft, 0.0, 1.0)


def _mask_from_parsing(labels: np.ndarray) -> np.ndarray:
    skin = parts_mask(labels, SKIN_LABELS)
    features = parts_mask(labels, FEATURE_LABELS)
    unit = _face_unit(skin)
    # Stay a few units away from the features: the soft edge must not reach them.
    near_features = cv2.dilate(features.astype(np.uint8), disk(3.0 * unit)).astype(bool)
    return _soften(skin & ~near_features, unit)


def skin_mask(image, parsing=None) -> np.ndarray:
    """Soft mask of the retouchable skin.

    Parameters
    ----------
    image : array_like or path
        ``H×W×3`` RGB in [0, 1] (anything :func:`read_image` accepts).
    parsing : array_like or path, optional
        CelebAMask-HQ label map (any size; resized nearest-neighbour).  Skin
        is labels 1 (skin), 2 (nose), 8/9 (ears), 17 (neck), kept a few face
        units away from eyes, brows, lips, mouth and glasses.  Without it the
        built-in face parser (:func:`pvgcl.vectorization.parsing.parse_face`)
        provides the labels — the same skin the vectorizer uses.

    Returns
    -------
    numpy.ndarray
        ``H×W`` float32 in [0, 1]; 1 inside skin, falling smoothly to 0 at
        its boundary.
    """
    rgb = read_image(image)
    if parsing is None:
        from .parsing import parse_checked
        return _mask_from_parsing(parse_checked(rgb))
    return _mask_from_parsing(read_label_map(parsing, rgb.shape))


_skin_mask = skin_mask  # auto_retouch's parameter shadows the function's name


def _check_mask(mask, shape) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.shape != tuple(shape) or mask.dtype.kind not in ("f", "u", "b"):
        raise InputError(f"skin mask must be an H×W array of shape {tuple(shape)}, got "
                         f"shape {mask.shape} dtype {mask.dtype}")
    if mask.dtype.kind == "u":
        mask = mask > 0
    mask = mask.astype(np.float32)
    if not np.isfinite(mask).all() or mask.min() < 0 or mask.max() > 1:
        raise InputError("skin mask values must lie in [0, 1]")
    return mask


def _compact_spots(mask: np.ndarray, unit: float) -> np.ndarray:
    """The connected components of ``mask`` that are blemish-sized and compact."""
    out = np.zeros(mask.shape, dtype=bool)
    binary = mask.astype(np.uint8)
    # Labelling with statistics is costly per pixel: only label the bounding
    # box of the (usually sparse) mask.
    x, y, width, height = cv2.boundingRect(binary)
    if width == 0:
        return out
    window = (slice(y, y + height), slice(x, x + width))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(binary[window], connectivity=8)
    side = 2.0 * BLEMISH_RADIUS * unit + 1.0
    extent = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    compact = (extent <= side) & (stats[:, cv2.CC_STAT_AREA] >= BLEMISH_FILL * extent ** 2)
    compact[0] = False
    out[window] = compact[labels]
    return out


def _reduction(size_px: float, min_px: float) -> int:
    """Largest factor in :data:`REDUCTIONS` that keeps ``size_px / factor``
    at least ``min_px`` pixels (1 when even halving would not)."""
    for factor in sorted(REDUCTIONS, reverse=True):
        if size_px / factor >= min_px:
            return factor
    return 1


def _shrink(image: np.ndarray, factor: int) -> np.ndarray:
    """Area-average reduction by an integer factor (identity for 1)."""
    if factor == 1:
        return image
    height, width = image.shape[:2]
    return cv2.resize(image, (max(1, width // factor), max(1, height // factor)),
                      interpolation=cv2.INTER_AREA)


def _expand(image: np.ndarray, shape) -> np.ndarray:
    """Bilinear enlargement back to ``shape`` (H, W) (identity if equal)."""
    if image.shape[:2] == tuple(shape):
        return image
    return cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def _blemish_mask(luma: np.ndarray, region: np.ndarray, unit: float) -> np.ndarray:
    """Soft mask of spots smaller than the blemish radius inside ``region``.

    The closing and opening (four passes of a disc of ``BLEMISH_RADIUS``
    units, the retouch's dearest step) run on the luminance quantised to
    8 bits, where OpenCV's morphology is about 3× faster than on float32,
    with the disc split into rectangles (:func:`_disk_rectangles`).
    The contrast test then compares whole levels: the detected spots differ
    from a float32 detector only where a spot's contrast lies within one
    level (1/255) of :data:`BLEMISH_CONTRAST`.
    """
    levels = np.rint(luma * 255.0).astype(np.uint8)
    radius = BLEMISH_RADIUS * unit
    closed = _disk_morph(_disk_morph(levels, radius, dilate=True), radius, dilate=False)
    opened = _disk_morph(_disk_morph(levels, radius, dilate=False), radius, dilate=True)
    dark = cv2.subtract(closed, levels)
    bright = cv2.subtract(levels, opened)
    threshold = BLEMISH_CONTRAST * 255.0
    spots = ((dark > threshold) | (bright > threshold)) & region
    if not spots.any():
        return np.zeros(luma.shape, dtype=np.float32)
    # Blemishes are compact; wrinkles, lashes and creases are long and thin
    # and are left alone (removing them smears the face).
    spots = _compact_spots(spots, unit)
    if not spots.any():
        return np.zeros(luma.shape, dtype=np.float32)
    # Cover the spot's soft rim too, then feather.
    grown = cv2.dilate(spots.astype(np.uint8), disk(unit)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(grown, (0, 0), 0.5 * unit) * 1.5, 0.0, 1.0)


def _broad_blur(plane: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a wide σ, computed on a reduced copy (same result to
    well under a grey level for such smooth output, several times faster)."""
    factor = int(sigma // BROAD_BLUR_STEP)
    if factor < 2:
        return cv2.GaussianBlur(plane, (0, 0), sigma)
    height, width = plane.shape[:2]
    small = cv2.resize(plane, (max(1, width // factor), max(1, height // factor)),
                       interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), sigma / factor)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def _fill_from_surroundings(rgb: np.ndarray, holes: np.ndarray, unit: float,
                            valid: np.ndarray | None = None) -> np.ndarray:
    """Replace ``holes`` (soft, H×W) by a normalised Gaussian average of the rest.

    The average is wide (σ = ``BLEMISH_RADIUS`` units) and therefore smooth:
    numerator and denominator are blurred, and divided, on a copy reduced as
    in :func:`_broad_blur`; only the blend with the holes is full size.
    """
    weight = 1.0 - holes
    if valid is not None:
        weight = weight * valid
    sigma = BLEMISH_RADIUS * unit
    factor = int(sigma // BROAD_BLUR_STEP)
    if factor < 2:
        factor, step_sigma = 1, sigma
    else:
        step_sigma = sigma / factor
    num = cv2.GaussianBlur(_shrink(cv2.multiply(rgb, repeat_plane(weight)), factor), (0, 0),
                           step_sigma)
    den = cv2.GaussianBlur(_shrink(weight, factor), (0, 0), step_sigma)
    fill = _expand(num / np.maximum(den, 1e-4)[:, :, None], holes.shape)
    return cv2.add(rgb, cv2.multiply(cv2.subtract(fill, rgb), repeat_plane(holes)))


def _box(plane: np.ndarray, radius: int) -> np.ndarray:
    size = 2 * radius + 1
    return cv2.boxFilter(plane, -1, (size, size), borderType=cv2.BORDER_REFLECT)


def _guided_luma(luma: np.ndarray, radius: int, eps: float):
    """Self-guided grey guided filter of ``luma`` (He et al.): returns
    ``(low, a)``, the edge-preserving low layer and the mean of the local
    linear coefficient ``a`` (≈ 1 on edges and features, ≈ 0 on flat skin).

    The coefficients are smooth, so they are computed on a copy reduced so
    the window keeps :data:`GUIDED_MIN_RADIUS` pixels and enlarged
    bilinearly; the linear model ``low = a·luma + b`` is then applied at full
    resolution, so edges stay as sharp as in the input (the "fast guided
    filter" of He & Sun 2015).  A grey guide is a true edge-preserving
    filter; a colour guide on skin, whose channels are nearly collinear, is
    ill-conditioned and acts like a box blur.
    """
    factor = _reduction(radius, GUIDED_MIN_RADIUS)
    small = _shrink(luma, factor)
    r = max(1, int(round(radius / factor)))
    mean = _box(small, r)
    var = np.maximum(_box(small * small, r) - mean * mean, 0.0)
    a = var / (var + np.float32(eps))
    b = mean - a * mean
    a = _expand(_box(a, r), luma.shape)
    b = _expand(_box(b, r), luma.shape)
    return a * luma + b, a


def _masked_blur(image: np.ndarray, weight: np.ndarray, sigma: float,
                 reduce: bool = True) -> np.ndarray:
    """Normalised Gaussian average of ``image`` (H×W or H×W×C) with the
    per-pixel ``weight`` (H×W).  Smooth, so (as in :func:`_broad_blur`)
    weighted image and weight are reduced, blurred and divided small, and
    only the quotient is enlarged."""
    factor = int(sigma // BROAD_BLUR_STEP) if reduce else 1
    factor, step = (1, sigma) if factor < 2 else (factor, sigma / factor)
    w = weight if image.ndim == 2 else weight[:, :, None]
    num = cv2.GaussianBlur(_shrink(image * w, factor), (0, 0), step)
    den = cv2.GaussianBlur(_shrink(weight, factor), (0, 0), step)
    if image.ndim == 3:
        den = den[:, :, None]
    return _expand(num / np.maximum(den, 1e-4), weight.shape)


def _white_excess(pixels: np.ndarray, local: np.ndarray, hi: int, lo: int) -> np.ndarray:
    """``s`` of ``pixels = k·local + s`` (per pixel, from the range between
    the skin's strongest channel ``hi`` and weakest ``lo``; see
    :func:`_shine`); 0 where ``local`` is nearly grey."""
    m_hi, m_lo = local[:, :, hi], local[:, :, lo]
    p_hi, p_lo = pixels[:, :, hi], pixels[:, :, lo]
    m_range = m_hi - m_lo
    excess = p_hi - (p_hi - p_lo) / np.maximum(m_range, 1e-3) * m_hi
    # Grey skin (monochrome photos) has no chroma to tell glare by.
    return excess * np.clip(m_range * (1.0 / SHINE_MIN_CHROMA) - 1.0, 0.0, 1.0)


def _shine(work: np.ndarray, region: np.ndarray, unit: float) -> np.ndarray:
    """Achromatic glare (H×W) to subtract from ``work``.

    Under white light a skin pixel is ``k·M + s`` (``M`` the local diffuse
    skin colour, ``s`` a white specular term): the channel range gives
    ``k = range(p) / range(M)`` and so ``s = p_hi − k·M_hi``, where ``hi`` /
    ``lo`` are ``M``'s strongest and weakest channels.  ``M`` is the skin's
    broad mean colour (normalised Gaussian inside the mask), so ``s`` is the
    *local* excess of whiteness, consistent with the local chroma; removing
    it restores the surrounding skin's colour instead of greying it (the
    image-wide clusters of Shen & Zheng split a face into patches whose
    ratios differ, and subtracting their ``S`` left grey blotches).  Only a
    brightening counts (``s`` is capped by the luma's excess over the local
    level) and a little sheen is left (``SHINE_FLOOR``).
    """
    sigma = SHINE_SCALE * unit
    weight = (region > 0.5).astype(np.float32)
    smooth = cv2.GaussianBlur(work, (0, 0), SHINE_DETAIL * unit)
    smooth_luma = cv2.transform(smooth, _LUMA[None, :])
    # The skin's strongest and weakest channels (red and blue for any skin
    # tone), from its mean colour: one choice for the window.
    mean = work[region > 0.5].mean(axis=0) if (region > 0.5).any() else work.mean(axis=(0, 1))
    hi, lo = int(np.argmax(mean)), int(np.argmin(mean))
    # Two passes: the second measures against a level that leaves out the
    # whitish pixels found by the first, so a glare does not raise its own
    # reference.
    for _ in range(2):
        local = _masked_blur(work, weight, sigma)
        excess = _white_excess(smooth, local, hi, lo)
        weight = (region > 0.5) * np.exp(-np.maximum(excess - SHINE_FLOOR, 0.0)
                                         * (1.0 / SHINE_EXCLUDE))
        weight = weight.astype(np.float32)
    level = cv2.transform(local, _LUMA[None, :])
    glare = np.minimum(excess - SHINE_FLOOR, smooth_luma - level)
    # A white excess far beyond skin glare is a reflection (spectacle
    # lenses) or blown-out light: de-shining it would only grey it.
    glare *= np.clip(2.0 - excess * (1.0 / SHINE_MAX), 0.0, 1.0)
    # Fade in over SHINE_FADE units from the mask's edge: de-shining is a
    # broad change, and a step at the edge (a hole for an eye, a stray hair
    # strand, the hairline) would show as a bright rim.
    inside = cv2.distanceTransform((region > 0.5).astype(np.uint8), cv2.DIST_L2, 3)
    fade = np.minimum(inside * (1.0 / (SHINE_FADE * unit)), 1.0)
    return np.maximum(glare, 0.0) * (SHINE_REMOVAL * region * fade)


def _retouch_window(original: np.ndarray, region: np.ndarray, unit: float) -> np.ndarray:
    """The retouched skin of a window (before blending with ``region``)."""
    # Shine: subtract the local white excess (restores the skin's chroma).
    # The glare map is smooth (pre-smoothed by SHINE_DETAIL units): computed
    # on a reduced copy and enlarged.
    factor = _reduction(2.0 * SHINE_DETAIL * unit, 1.5)
    glare = _shine(_shrink(original, factor), _shrink(region, factor), unit / factor)
    work = cv2.subtract(original, repeat_plane(_expand(glare.astype(np.float32), region.shape)))
    np.maximum(work, 0.0, out=work)

    # Blemishes: small spots in the luminance, filled from the surrounding skin.
    luma = cv2.transform(work, _LUMA[None, :])
    spots = _blemish_mask(luma, region > 0.5, unit) * region
    if spots.any():
        work = _fill_from_surroundings(work, spots, unit, valid=region)
        luma = cv2.transform(work, _LUMA[None, :])

    # Frequency separation of the luminance only (colour is treated apart,
    # so nothing is desaturated):
    #   luma' = low + MID_KEEP·blur(detail) + TEXTURE_KEEP·(detail − blur(detail)),
    #   detail = luma − low,
    # with ``low`` from a grey guided filter, so detail ≈ 0 across strong
    # edges (contours, nostrils, lash lines): they stay sharp, no halo.
    low, _ = _guided_luma(luma, max(1, int(round(SMOOTH_RADIUS * unit))), SMOOTH_EPS)
    detail = luma - low
    mid = cv2.GaussianBlur(detail, (0, 0), TEXTURE_SIGMA * unit)
    new_luma = low + TEXTURE_KEEP * detail + (MID_KEEP - TEXTURE_KEEP) * mid

    # Colour: chromaticity ``rgb / luma`` (luma 1 by construction) evened
    # towards its normalised average over the skin; shading and the new
    # luminance multiply back, so tone is evened without a colour shift.
    #   out = (CHROMA_KEEP·c + (1 − CHROMA_KEEP)·even) · luma',  c = work / luma,
    # with ``even`` the normalised average of ``c`` over the skin: smooth, so
    # computed on a reduced copy; the full-size work is two weighted sums.
    safe = np.maximum(luma, CHROMA_MIN_LUMA)
    target = new_luma + (safe - luma)         # = new_luma except in deep shadow
    if CHROMA_KEEP >= 1.0:
        return cv2.multiply(work, repeat_plane(target / safe))
    sigma = CHROMA_SIGMA * unit
    factor = _reduction(sigma, CHROMA_MIN_STEP)
    small = _shrink(work, factor) / np.maximum(_shrink(luma, factor), CHROMA_MIN_LUMA)[:, :, None]
    weight = (_shrink(region, factor) > 0.5).astype(np.float32)
    even = _expand(_masked_blur(small, weight, sigma / factor, reduce=False), luma.shape)
    return cv2.add(cv2.multiply(work, repeat_plane(CHROMA_KEEP * target / safe)),
                   cv2.multiply(even, repeat_plane((1.0 - CHROMA_KEEP) * target)))


def _support(mask: np.ndarray, margin: int):
    """Row and column slices of the bounding box of ``mask > 0``, grown by
    ``margin`` pixels and clipped to the image."""
    x, y, w, h = cv2.boundingRect((mask > 0).astype(np.uint8))
    height, width = mask.shape
    return (slice(max(0, y - margin), min(height, y + h + margin)),
            slice(max(0, x - margin), min(width, x + w + margin)))


def auto_retouch(image, skin_mask=None, parsing=None, highlight=None) -> np.ndarray:
    """Automatic skin retouch ``I_r`` of a portrait.

    Parameters
    ----------
    image : array_like or path
        Portrait ``I``, ``H×W×3`` RGB in [0, 1].
    skin_mask : numpy.ndarray, optional
        ``H×W`` soft mask in [0, 1] of where to retouch; default
        :func:`skin_mask` of the image (with ``parsing`` if given).
    parsing : array_like or path, optional
        Face-parsing label map used when ``skin_mask`` is not given.
    highlight : numpy.ndarray, optional
        ``H×W`` :func:`pvgcl.illumination.highlights` of ``image`` (the
        pipeline passes it).  Only its shape is checked: glare is measured
        against the *local* skin colour (:func:`_shine`), because subtracting
        Shen & Zheng's clustered term left grey blotches on the skin.

    Returns
    -------
    numpy.ndarray
        ``H×W×3`` float32 in [0, 1]; equal to the input wherever the mask
        is 0.

    Raises
    ------
    InputError
        For an invalid image or a mask of the wrong shape or range.
    """
    return _auto_retouch(read_image(image), skin_mask, parsing, highlight)


def _auto_retouch(rgb, skin_mask, parsing, highlight) -> np.ndarray:
    """:func:`auto_retouch` of a validated H×W×3 float32 image (left as it is:
    the result is always a new array)."""
    if skin_mask is None:
        mask = _skin_mask(rgb, parsing)
    else:
        mask = _check_mask(skin_mask, rgb.shape[:2])
    if not mask.any():
        return rgb.copy()
    unit = _face_unit(mask > 0.5)

    # The shine model is local (see _shine): Shen & Zheng's image-wide
    # specular term is not needed, only checked when given.
    if highlight is not None and np.shape(highlight) != rgb.shape[:2]:
        raise InputError(f"highlight image has shape {np.shape(highlight)}; expected "
                         f"{rgb.shape[:2]} (H×W)")

    # Everything only matters where the mask is non-zero: work on its
    # bounding box, grown by the widest support used below.
    rows, cols = _support(mask, int(np.ceil(SUPPORT_MARGIN * unit)))
    region = mask[rows, cols]
    original = rgb[rows, cols]
    skin = _retouch_window(original, region, unit)
    out = rgb.copy()
    blended = cv2.add(original, cv2.multiply(repeat_plane(region), cv2.subtract(skin, original)))
    out[rows, cols] = np.clip(blended, 0.0, 1.0, out=blended)
    return out
