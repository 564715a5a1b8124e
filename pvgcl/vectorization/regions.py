"""Stage 5: highlight and shadow lights (hPR, sPR; paper §5.1).

Each region stands for one light of the photo, fitted as a soft light
(:mod:`pvgcl.light`: a polygon, a falloff σ and a peak amplitude), so that
removing it gives the light-free skin beneath, scaling it scales that light
and moving it moves it.  On a working grid of :data:`WORK_SIDE` pixels on the
longer side (lights are smooth; tracing at full resolution would only add
vertices and time):

1. **Light-free skin** ``B``: a robust, large-scale smoothing of the image
   inside the support (the facial skin): a normalised Gaussian convolution of
   width :data:`BASE_SCALE` × the support's size, repeated
   :data:`BASE_ITERATIONS` times with the pixels far from the last estimate
   (the lights themselves, by more than :data:`ROBUST_K` robust standard
   deviations) left out, so that ``B`` interpolates beneath them.
2. **Light layers**: highlights are added light, ``I − B``; shadows darken
   the albedo, so their layer is the relative darkening ``1 − Y(I)/Y(B)``
   (``Y`` the luma).  Both are median filtered (skin texture is not light).
3. **Blobs**: connected components of each layer above a threshold
   (:data:`ROBUST_K` robust deviations, at least :data:`MIN_CONTRAST`), opened
   and closed; those smaller than :data:`MIN_AREA_FRACTION` of the support go.
4. **Fit** per blob (least squares, on the support near the blob): the
   polygon is a level set of the blob at a share of its peak among
   :data:`LEVELS`, the falloff σ a multiple of the level set's radius among
   :data:`FEATHERS`; for each pair the best amplitude is solved in closed
   form, and the pair with the smallest residual wins.  A highlight's
   amplitude is per channel, kept near grey (the illuminant) within
   :data:`MAX_CHROMA`; a shadow's is ``−s · B̄`` (``B̄`` the skin colour
   beneath, ``s`` the fitted darkening), since shading scales each channel
   of the albedo in proportion.
5. At most :data:`MAX_REGIONS` regions survive, ranked by their light
   ``Σ |g|``, the strongest of each kind always kept.

:func:`add_regions` puts them into a PVG with ``origin=`` the extracted
state, so that the top-level residual field (which already holds the
photo's light) is compensated and an unedited PVG still renders the photo
(see :mod:`pvgcl.rasterize`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import InputError
from ..filters import median_filter
from ..light import soft_profile

#: The paper keeps "no more than ten" middle-level PRs so a user can edit them.
MAX_REGIONS = 10
#: Longer side of the grid the lights are fitted on, in pixels.
WORK_SIDE = 256
#: Median filter radius of the light layers on the working grid.
MEDIAN_RADIUS = 2
#: Width σ of the light-free smoothing, as a fraction of √(support area).
BASE_SCALE = 0.3
#: Robust re-estimations of the light-free skin.
BASE_ITERATIONS = 4
#: Pixels farther than this many robust deviations are light (left out of
#: the light-free skin; and the blob threshold).
ROBUST_K = 2.5
#: Blob thresholds at least: highlights in colour units, shadows in
#: relative darkening.
MIN_CONTRAST = 0.02
MIN_SHADE = 0.04
#: Components smaller than this fraction of the support are dropped.
MIN_AREA_FRACTION = 0.003
#: Opening and closing radii on the working grid.
OPEN_RADIUS = 1
MERGE_RADIUS = 2
#: Candidate polygons: level sets at these shares of a blob's peak.
LEVELS = (0.3, 0.5, 0.7)
#: Candidate falloffs σ, in units of the level set's equivalent radius.
FEATHERS = (0.3, 0.5, 0.75, 1.1)
#: The data of a blob's fit reach this many equivalent radii beyond it.
FIT_REACH = 1.5
#: A highlight's channels stay within this share of their mean (near-white light).
MAX_CHROMA = 0.25
#: approxPolyDP tolerance on the working grid, in pixels.
SIMPLIFY_TOLERANCE = 0.6
#: The support is eroded by this many working-grid pixels: parsing borders
#: bleed hair, lashes and background into the skin.
SUPPORT_EROSION = 1
#: Skin material test (:func:`same_material`): largest per-channel misfit
#: (colour units) and the range of shading of the light-free skin.
MATERIAL_TOLERANCE = 0.05
SHADING_RANGE = (0.45, 1.6)
#: Blobs fitted per kind at most (the strongest by mass).
MAX_CANDIDATES = 16
#: CelebAMask-HQ parts a region may be named after (the ids of the support).
PART_NAMES = {1: "skin", 2: "nose", 8: "ear", 9: "ear", 17: "neck"}
_LUMA = np.array([0.299, 0.587, 0.114], np.float32)


@dataclass
class RegionSpec:
    """One extracted light, in the input image's pixel coordinates.

    Attributes
    ----------
    kind : {"highlight", "shadow"}
    polygon : (N, 2) float64
        Outer boundary ``(x, y)``, implicitly closed.
    holes : list of (M, 2) float64
    amplitude : (3,) float64
        Peak change per channel in colour units (> 0 brightens).
    feather : float
        Falloff σ in input pixels.
    area : float
        Area of the polygon in input pixels.
    mass : float
        ``Σ |g|`` in colour units × input pixels, the ranking score.
    label : str or None
        Facial part under most of the region, when a label map was given.
    """

    kind: str
    polygon: np.ndarray
    holes: list = field(default_factory=list)
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    feather: float = 1.0
    area: float = 0.0
    mass: float = 0.0
    label: str | None = None


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def work_shape(shape) -> tuple:
    """``(h, w)`` of the working grid for an image of ``shape`` (never upsampled)."""
    height, width = shape[:2]
    factor = min(1.0, WORK_SIDE / max(height, width))
    return max(1, round(height * factor)), max(1, round(width * factor))


def _robust_sigma(values: np.ndarray) -> float:
    """1.4826 · median absolute deviation from the median."""
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def light_free(image_w: np.ndarray, support: np.ndarray) -> np.ndarray:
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
    sigma = max(2.0, BASE_SCALE * float(np.sqrt(support.sum())))
    luma = image_w @ _LUMA
    weight = support.astype(np.float32)
    base = image_w
    for _ in range(BASE_ITERATIONS):
        num = cv2.GaussianBlur(image_w * weight[..., None], (0, 0), sigma)
        den = cv2.GaussianBlur(weight, (0, 0), sigma)
        base = num / np.maximum(den, 1e-6)[..., None]
        resid = luma - base @ _LUMA
        spread = max(_robust_sigma(resid[support]), 1e-3)
        weight = (support & (np.abs(resid) <= ROBUST_K * spread)).astype(np.float32)
        if weight.sum() < 0.2 * support.sum():
            break
    return base.astype(np.float32)


def same_material(image_w: np.ndarray, base: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Support pixels whose colour is the light-free skin under some light.

    Each pixel is fitted as ``I ≈ s·B + h·(1, 1, 1)`` (shading ``s`` of the
    albedo plus white light ``h ≥ 0``); it is skin when the fit leaves at most
    :data:`MATERIAL_TOLERANCE` per channel and ``s`` lies in
    :data:`SHADING_RANGE`.  Eyes, brows, lashes and lips on a coarse skin mask
    fail it (another colour, or darker than any shading of the skin).

    Returns
    -------
    (h, w) bool
    """
    i = image_w.astype(np.float64)
    b = base.astype(np.float64)
    bb = (b * b).sum(axis=2)
    b1 = b.sum(axis=2)
    ib = (i * b).sum(axis=2)
    i1 = i.sum(axis=2)
    det = 3.0 * bb - b1 * b1
    safe = np.where(np.abs(det) > 1e-9, det, 1e-9)
    s = (3.0 * ib - b1 * i1) / safe
    h = (bb * i1 - b1 * ib) / safe
    dark = h < 0                     # no negative white light: shading alone
    s = np.where(dark, ib / np.maximum(bb, 1e-9), s)
    h = np.where(dark, 0.0, h)
    resid = np.abs(i - s[..., None] * b - h[..., None]).max(axis=2)
    return support & (resid <= MATERIAL_TOLERANCE) & (s >= SHADING_RANGE[0]) \
        & (s <= SHADING_RANGE[1])


def _components(layer, support, thresh, min_area):
    """Labelled cleaned components of ``layer ≥ thresh`` on the support."""
    binary = ((layer >= thresh) & support).astype(np.uint8)
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, _disk(OPEN_RADIUS))
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, _disk(MERGE_RADIUS)) & support
    n, lab, stats, _ = cv2.connectedComponentsWithStats(binary.astype(np.uint8), connectivity=8)
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_area]
    return lab, keep


def _level_polygon(layer, blob, level):
    """The outer polygon of ``layer ≥ level`` within ``blob`` (largest piece), or None."""
    binary = ((layer >= level) & blob).astype(np.uint8)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    approx = cv2.approxPolyDP(contour, SIMPLIFY_TOLERANCE, closed=True).reshape(-1, 2)
    if len(approx) < 3:
        return None
    return approx.astype(np.float64)


def _fit_blob(kind, layer, blob, data, base, weight, wshape):
    """The best soft light for one blob (step 4): ``(polygon, σ, amplitude,
    profile)`` in working-grid units, or None.

    ``data`` is the (h, w, 3) change the light must explain (``I − B``),
    ``weight`` (h, w) where the fit looks."""
    peak = float(layer[blob].max())
    best = None
    for share in LEVELS:
        polygon = _level_polygon(layer, blob, share * peak)
        if polygon is None:
            continue
        radius = max(1.0, float(np.sqrt(max(cv2.contourArea(polygon.astype(np.float32)), 1.0)
                                        / np.pi)))
        for factor in FEATHERS:
            sigma = max(0.8, factor * radius)
            prof = soft_profile(polygon, (), sigma, 1.0, wshape)
            if prof is None:
                continue
            fit = _amplitude_fit(kind, prof, data, base, weight)
            if fit is not None and (best is None or fit[1] < best[1]):
                best = (polygon, fit[1], sigma, fit[0], prof)
    if best is None:
        return None
    polygon, _, sigma, amplitude, prof = best
    return polygon, sigma, amplitude, prof


def _amplitude_fit(kind, prof, data, base, weight):
    """Least-squares amplitude of one candidate profile and its residual
    ``(amplitude (3,), sse)``; None when the light has the wrong sign."""
    y0, x0, m = prof
    win = (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1]))
    w = weight[win]
    d = data[win].astype(np.float64)
    mm = m.astype(np.float64)
    wm = w * mm
    norm = float((wm * mm).sum())
    if norm <= 1e-9:
        return None
    if kind == "highlight":
        amp = np.einsum("ij,ijc->c", wm, d) / norm
        mean = float(amp.mean())
        if mean <= 0:
            return None
        amp = mean + np.clip(amp - mean, -MAX_CHROMA * mean, MAX_CHROMA * mean)
    else:
        b = base[win].astype(np.float64)
        bm = b * mm[..., None]
        s = -float(np.einsum("ij,ijc->", w, bm * d)) / max(float(np.einsum("ij,ijc->", w, bm * bm)),
                                                           1e-12)
        if s <= 0:
            return None
        s = min(s, 0.95)
        colour = np.einsum("ij,ijc->c", wm, b) / float(wm.sum())
        amp = -s * colour
    model = mm[..., None] * amp
    # the residual over the fit area up to a constant of the blob (the data's
    # own energy there): where the profile is zero the model changes nothing
    sse = float((w[..., None] * ((d - model) ** 2 - d ** 2)).sum())
    return amp, sse


def _candidates(kind, layer, data, base, support, labels_w, scale_xy, min_area):
    """The fitted lights of one kind on the working grid, as RegionSpecs."""
    values = layer[support]
    floor = MIN_CONTRAST if kind == "highlight" else MIN_SHADE
    thresh = max(floor, float(np.median(values)) + ROBUST_K * _robust_sigma(values))
    lab, keep = _components(layer, support, thresh, min_area)
    if not keep:
        return []
    masses = [float(np.clip(layer[lab == i], 0, None).sum()) for i in keep]
    order = [keep[j] for j in np.argsort(masses)[::-1][:MAX_CANDIDATES]]
    sx, sy = scale_xy
    specs = []
    others = lab > 0
    for i in order:
        blob = lab == i
        ys, xs = np.nonzero(blob)
        reach = int(np.ceil(FIT_REACH * np.sqrt(blob.sum() / np.pi))) + 2
        area = np.zeros_like(blob)
        area[max(0, ys.min() - reach):ys.max() + reach + 1,
             max(0, xs.min() - reach):xs.max() + reach + 1] = True
        # the fit sees this blob and the light-free skin around it, not other lights
        weight = (area & support & (blob | ~others)).astype(np.float64)
        fit = _fit_blob(kind, layer, blob, data, base, weight, layer.shape)
        if fit is None:
            continue
        polygon, sigma, amplitude, (y0, x0, m) = fit
        specs.append(RegionSpec(
            kind=kind, polygon=_to_image(polygon, sx, sy), holes=[], amplitude=amplitude,
            feather=float(sigma * np.sqrt(sx * sy)),
            area=float(cv2.contourArea(polygon.astype(np.float32))) * sx * sy,
            mass=float(np.abs(amplitude).mean() * m.sum()) * sx * sy,
            label=_part_label(labels_w, blob)))
    return specs


def _part_label(labels_w, blob):
    if labels_w is None:
        return None
    ids = labels_w[blob]
    ids = ids[np.isin(ids, list(PART_NAMES))]
    return PART_NAMES[int(np.bincount(ids).argmax())] if ids.size else None


def _to_image(points: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Working-grid pixel coordinates → input pixel coordinates (centres aligned)."""
    out = np.empty_like(points, dtype=np.float64)
    out[:, 0] = (points[:, 0] + 0.5) * sx - 0.5
    out[:, 1] = (points[:, 1] + 0.5) * sy - 0.5
    return out


def _select(specs, max_regions):
    """The strongest of each kind first, then the rest by mass."""
    by_mass = sorted(specs, key=lambda s: -s.mass)
    chosen = []
    for kind in ("highlight", "shadow"):
        best = next((s for s in by_mass if s.kind == kind), None)
        if best is not None and len(chosen) < max_regions:
            chosen.append(best)
    for spec in by_mass:
        if len(chosen) >= max_regions:
            break
        if not any(spec is c for c in chosen):
            chosen.append(spec)
    # Highlights above shadows in the blending order, each kind by mass.
    return sorted(chosen, key=lambda s: (s.kind == "highlight", -s.mass))


def _check_inputs(image, support, labels, max_regions):
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image must be H×W×3, got shape {img.shape}")
    if img.dtype.kind not in "fui" or not np.isfinite(img).all():
        raise InputError("image must be a finite real array")
    shape = img.shape[:2]
    if support is not None:
        support = np.asarray(support)
        if support.shape != shape:
            raise InputError(f"support mask must be an H×W array matching the image "
                             f"{shape[0]}×{shape[1]}, got shape {support.shape}")
    if labels is not None and np.shape(labels) != shape:
        raise InputError(f"labels must be an H×W array matching the image, got shape "
                         f"{np.shape(labels)}")
    try:
        max_regions = int(max_regions)
    except (TypeError, ValueError):
        raise InputError(f"max_regions must be an integer, got {max_regions!r}") from None
    if max_regions < 0:
        raise InputError(f"max_regions must be ≥ 0, got {max_regions}")
    return img, support, max_regions


def extract_regions(image, support=None, labels=None, max_regions=MAX_REGIONS, ctx=None) -> list:
    """The photo's highlights and shadows as soft lights (see the module docstring).

    Parameters
    ----------
    image : (H, W, 3) float array
        The portrait ``I`` in [0, 1].
    support : (H, W) bool array, optional
        Where lights may lie, normally the facial skin (skin, nose, ears,
        neck): elsewhere eyes, teeth, hair and background are other
        materials, not the face's illumination.  ``None``: the whole image.
    labels : (H, W) int array, optional
        CelebAMask-HQ label ids; names each region after the part under it.
    max_regions : int
        At most this many regions in all (default :data:`MAX_REGIONS`).
    ctx : device specification or DeviceContext, optional
        Device for the median filter.

    Returns
    -------
    list of RegionSpec
        Shadows first, then highlights (blending order), each kind by
        decreasing mass.
    """
    img, support, max_regions = _check_inputs(image, support, labels, max_regions)
    shape = img.shape[:2]
    wshape = work_shape(shape)
    sx, sy = shape[1] / wshape[1], shape[0] / wshape[0]
    image_w = cv2.resize(np.clip(img.astype(np.float32), 0, 1), (wshape[1], wshape[0]),
                         interpolation=cv2.INTER_AREA)
    if support is None:
        support_w = np.ones(wshape, dtype=bool)
    else:
        sup = cv2.resize(support.astype(np.float32), (wshape[1], wshape[0]),
                         interpolation=cv2.INTER_AREA) > 0.5
        support_w = cv2.erode(sup.astype(np.uint8), _disk(SUPPORT_EROSION)) > 0
    labels_w = None
    if labels is not None:
        labels_w = cv2.resize(np.asarray(labels).astype(np.uint8), (wshape[1], wshape[0]),
                              interpolation=cv2.INTER_NEAREST)
    if max_regions == 0 or support_w.sum() < 16:
        return []
    base = light_free(image_w, support_w)
    skin = same_material(image_w, base, support_w)
    if skin.sum() >= 16:
        support_w = skin
        base = light_free(image_w, support_w)
    change = image_w - base
    luma_b = np.maximum(base @ _LUMA, 1e-3)
    layers = np.stack([change @ _LUMA, -(change @ _LUMA) / luma_b], axis=2).astype(np.float32)
    layers = median_filter(layers, MEDIAN_RADIUS, ctx=ctx)
    min_area = max(4.0, MIN_AREA_FRACTION * float(support_w.sum()))
    specs = []
    for index, kind in enumerate(("highlight", "shadow")):
        specs += _candidates(kind, layers[:, :, index], change, base, support_w, labels_w,
                             (sx, sy), min_area)
    return _select(specs, max_regions)


def add_regions(pvg, specs) -> list:
    """Add extracted lights to ``pvg``, each with ``origin=`` its extracted state.

    Returns
    -------
    list of pvgcl.Region
    """
    added = []
    for spec in specs:
        origin = {"profile": "soft", "polygon": spec.polygon, "holes": list(spec.holes),
                  "amplitude": spec.amplitude, "feather": spec.feather, "opacity": 1.0}
        added.append(pvg.add_region(spec.polygon, kind=spec.kind, holes=list(spec.holes),
                                    amplitude=spec.amplitude, feather=spec.feather,
                                    label=spec.label, origin=origin))
    return added
