"""Stage 5: highlight and shadow Poisson regions (hPR, sPR; paper §5.1).

The highlight image ``I_h`` and the shadow image ``I_s`` (Shen & Zheng's
specular component of ``I`` and of ``1 − I``, :mod:`pvgcl.illumination`) are
turned into a handful of large, editable regions:

1. Both maps are reduced to a working grid of :data:`WORK_SIDE` pixels on the
   longer side (regions are large and smooth: tracing them at full resolution
   would only add vertices and time) and median filtered there, which softens
   their boundaries as the paper asks.
2. Each map is thresholded inside the *support* (the facial skin; see
   :func:`extract_regions`) at the :data:`THRESHOLD_QUANTILE` quantile of its
   values there, but never below :data:`MIN_CONTRAST` above their median, so
   an image without highlights (or shadows) yields no region.
3. A morphological opening removes specks and a closing merges blobs closer
   than :data:`MERGE_RADIUS`; components smaller than
   :data:`MIN_AREA_FRACTION` of the support are dropped.
4. Outer boundaries and holes come from ``cv2.findContours`` with
   ``RETR_CCOMP`` and are simplified with ``cv2.approxPolyDP``.
5. The integral Laplacian P is fitted to the data.  A region with P = 1
   renders (Dirichlet zero far away) as a dome ``r`` (its pattern is
   ``−1/|Ω′|`` on Ω′ and ``+1/|Ω∖Ω′|`` on the ring, renderer convention), so
   P is the least-squares amplitude ``P = Σ_Ω r·e / Σ_Ω r²`` of the dome that
   best matches the region's excess ``e = max(c − median, 0)`` over the
   map's median on the support (``c`` the median filtered map; ``+I_h``
   brightens, ``−I_s`` darkens, so shadows get
   P < 0).  The literal ``P = −Σ_{Ω′} Δc`` of Eq. 7 measures only the
   flux of ``c`` through ``∂Ω′``: it vanishes on plateau-shaped maps
   (saturated shadows of a beard or under the chin), whose rise lies in the
   ring, and so the fit is used instead.  ``r`` comes from a fast sine
   transform solve on the region's padded window.  Highlights are white light, so
   their P is equal on the three channels; a shadow darkens each channel in
   proportion to the colour it falls on (shading multiplies albedo), so a
   shadow's P is scaled per channel by the region's mean colour relative to
   its grey level.
6. At most :data:`MAX_REGIONS` regions survive, ranked by their mass
   ``Σ_Ω e``; the strongest region of each kind is always kept
   so that a portrait with both highlights and shadows gets both kinds.

:func:`add_regions` puts them into a PVG with ``origin=`` set to the
extracted state, so that the top-level residual field (which already holds
the highlights and shadows) is compensated and an unedited PVG still renders
the photo (see :mod:`pvgcl.rasterize`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import InputError
from .._validate import check_map
from ..filters import disk, median_filter
from ..model import default_delta
from ..rasterize import region_pattern

#: The paper keeps "no more than ten" middle-level PRs so a user can edit them.
MAX_REGIONS = 10
#: Longer side of the grid the regions are traced on, in pixels.
WORK_SIDE = 256
#: Median filter radius on the working grid (7×7 window, ~3 % of the side).
MEDIAN_RADIUS = 3
#: Quantile of a map's values on the support used as its threshold.
THRESHOLD_QUANTILE = 0.85
#: The threshold is at least this far above the map's median on the support
#: (map units, i.e. colour units in [0, 1]): weaker variations are not light.
MIN_CONTRAST = 0.03
#: Opening radius on the working grid: removes specks and one-pixel bridges.
OPEN_RADIUS = 1
#: Closing radius on the working grid: merges blobs this close together.
MERGE_RADIUS = 3
#: Components (and holes) smaller than this fraction of the support are dropped.
MIN_AREA_FRACTION = 0.004
#: approxPolyDP tolerance on the working grid, in pixels.
SIMPLIFY_TOLERANCE = 0.7
#: The support is eroded by this many working-grid pixels: parsing borders
#: bleed hair, lashes and background into the skin, where the maps are high.
SUPPORT_EROSION = 2
#: The dome of a unit region is solved on its window padded by this fraction
#: of the window size (at least PAD_MIN pixels) with zero far away.
PAD_FRACTION = 0.5
PAD_MIN = 8
#: CelebAMask-HQ parts a region may be named after (the ids of the support).
PART_NAMES = {1: "skin", 2: "nose", 8: "ear", 9: "ear", 17: "neck"}

#: Shading fallback (:func:`shading_map`): chromaticity tolerance (per
#: channel of ``I / ΣI``) of the skin's own material, the least darkening
#: below the skin's median that counts (luma units), and the least share of
#: the support that must keep the skin's chromaticity.
SHADING_CHROMA_TOLERANCE = 0.03
SHADING_MIN_CONTRAST = 0.06
SHADING_MIN_SUPPORT = 0.3

_KIND_SIGN = {"highlight": 1.0, "shadow": -1.0}


@dataclass
class RegionSpec:
    """One extracted Poisson region, in the input image's pixel coordinates.

    Attributes
    ----------
    kind : {"highlight", "shadow"}
    polygon : (N, 2) float64
        Outer boundary ``(x, y)``, implicitly closed.
    holes : list of (M, 2) float64
    laplacian : (3,) float64
        Integral Laplacian P (paper sign: > 0 brightens).
    delta : float
        Shrink distance δ in pixels (5 % of the bounding-box diagonal).
    area : float
        Area of Ω in pixels of the input image.
    mass : float
        ``Σ_Ω max(c − median, 0)`` in colour units × input pixels, the ranking score.
    label : str or None
        Facial part under most of the region, when a label map was given.
    """

    kind: str
    polygon: np.ndarray
    holes: list = field(default_factory=list)
    laplacian: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta: float = 1.0
    area: float = 0.0
    mass: float = 0.0
    label: str | None = None


def work_shape(shape) -> tuple:
    """``(h, w)`` of the working grid for an image of ``shape`` (never upsampled)."""
    height, width = shape[:2]
    factor = min(1.0, WORK_SIDE / max(height, width))
    return max(1, round(height * factor)), max(1, round(width * factor))


def _to_work(arr: np.ndarray, wshape) -> np.ndarray:
    if arr.shape[:2] == wshape:
        return arr.astype(np.float32, copy=True)
    return cv2.resize(arr.astype(np.float32), (wshape[1], wshape[0]), interpolation=cv2.INTER_AREA)


def _threshold(values: np.ndarray, min_contrast: float = MIN_CONTRAST):
    """``(threshold, median)`` of a map's values on the support."""
    median, upper = np.quantile(values, [0.5, THRESHOLD_QUANTILE])
    return float(max(upper, median + min_contrast)), float(median)


def _binary(comp: np.ndarray, support: np.ndarray, thresh: float, min_area: float) -> np.ndarray:
    """Thresholded, cleaned and merged component mask on the working grid."""
    binary = ((comp >= thresh) & support).astype(np.uint8)
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, disk(OPEN_RADIUS))
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, disk(MERGE_RADIUS))
    # Small holes are noise inside one highlight; fill them before tracing.
    inverse = 1 - binary
    n, lab, stats, _ = cv2.connectedComponentsWithStats(inverse, connectivity=4)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < min_area)
    if small.size:
        binary[np.isin(lab, small) & (inverse > 0)] = 1
    return binary


def _polygons(binary: np.ndarray, min_area: float):
    """``(outer, [holes])`` per component, working-grid coordinates."""
    contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    hierarchy = hierarchy[0]
    out = []
    for i, contour in enumerate(contours):
        if hierarchy[i][3] != -1:          # a hole: handled with its parent
            continue
        if cv2.contourArea(contour) + 0.5 * len(contour) < min_area:
            continue
        outer = _simplify(contour)
        if outer is None:
            continue
        holes = []
        child = hierarchy[i][2]
        while child != -1:
            hole = _simplify(contours[child])
            if hole is not None and cv2.contourArea(contours[child]) >= min_area:
                holes.append(hole)
            child = hierarchy[child][0]
        out.append((outer, holes))
    return out


def _simplify(contour):
    approx = cv2.approxPolyDP(contour, SIMPLIFY_TOLERANCE, closed=True)
    pts = approx.reshape(-1, 2).astype(np.float64)
    return pts if len(pts) >= 3 else None


def _candidates(kind, comp, support, image_w, labels_w, scale_xy, min_area,
                min_contrast=MIN_CONTRAST):
    """All regions of one kind on the working grid, with P and mass."""
    values = comp[support]
    if values.size == 0:
        return []
    thresh, level = _threshold(values, min_contrast)
    binary = _binary(comp, support, thresh, min_area)
    if not binary.any():
        return []
    sign = _KIND_SIGN[kind]
    wshape = comp.shape
    sx, sy = scale_xy
    specs = []
    for outer, holes in _polygons(binary, min_area):
        delta_w = default_delta(outer)
        unit = region_pattern(outer, holes, (1.0, 1.0, 1.0), delta_w, wshape)
        if unit is None:
            continue
        window = unit.window
        omega = unit.support
        excess = np.clip(comp[window][omega] - level, 0.0, None).astype(np.float64)
        dome = unit_response(unit.pattern[..., 0])[omega]
        p = sign * float(dome @ excess) / max(float(dome @ dome), 1e-30)
        # A dome that does not brighten (highlight) or darken (shadow) the
        # region would be an edit, not the photo's light.
        if p * sign <= 0:
            continue
        mass = float(excess.sum()) * sx * sy
        if kind == "shadow":
            colour = image_w[window][omega].mean(axis=0).astype(np.float64)
            grey = float(colour.mean())
            tint = colour / grey if grey > 1e-6 else np.ones(3)
        else:
            tint = np.ones(3)
        label = None
        if labels_w is not None:
            ids = labels_w[window][omega]
            ids = ids[np.isin(ids, list(PART_NAMES))]
            if ids.size:
                label = PART_NAMES[int(np.bincount(ids).argmax())]
        specs.append(RegionSpec(
            kind=kind,
            polygon=_to_image(outer, sx, sy),
            holes=[_to_image(h, sx, sy) for h in holes],
            laplacian=p * tint,
            delta=0.0,
            area=float(omega.sum()) * sx * sy,
            mass=mass,
            label=label,
        ))
    for spec in specs:
        spec.delta = default_delta(spec.polygon)
    return specs


def unit_response(pattern: np.ndarray) -> np.ndarray:
    """Solve ``Δ₅ r = pattern`` on a padded window with ``r = 0`` beyond it.

    Parameters
    ----------
    pattern : (h, w) array
        Right-hand side in the renderer's convention (``Σ neighbours − 4u``).

    Returns
    -------
    (h, w) float64
        ``r`` on the unpadded window.
    """
    from scipy.fft import dstn

    h, w = pattern.shape
    py = max(PAD_MIN, int(PAD_FRACTION * h))
    px = max(PAD_MIN, int(PAD_FRACTION * w))
    f = np.zeros((h + 2 * py, w + 2 * px))
    f[py:py + h, px:px + w] = pattern
    n, m = f.shape
    # Eigenvalues of the 5-point Dirichlet Laplacian in the DST-I basis.
    ly = 2.0 * np.cos(np.pi * np.arange(1, n + 1) / (n + 1)) - 2.0
    lx = 2.0 * np.cos(np.pi * np.arange(1, m + 1) / (m + 1)) - 2.0
    coeff = dstn(f, type=1, norm="ortho") / (ly[:, None] + lx[None, :])
    return dstn(coeff, type=1, norm="ortho")[py:py + h, px:px + w]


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


def extract_regions(highlight, shadow, image, support=None, labels=None,
                    max_regions=MAX_REGIONS, ctx=None) -> list:
    """Highlight and shadow Poisson regions of a portrait (paper §5.1).

    Parameters
    ----------
    highlight, shadow : (H, W) float array
        ``I_h`` and ``I_s`` in [0, 1] (:func:`pvgcl.illumination.highlights`
        and :func:`~pvgcl.illumination.shadows`).
    image : (H, W, 3) float array
        The portrait ``I`` in [0, 1]; its colours tint the shadows.
    support : (H, W) bool array, optional
        Where regions may lie, normally the facial skin (skin, nose, ears,
        neck).  Outside it the specular maps respond to eyes, teeth, hair
        and background, which are not the illumination of the face.
        ``None`` allows the whole image.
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
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image must be H×W×3, got shape {img.shape}")
    shape = img.shape[:2]
    h_map = check_map(highlight, "highlight image", shape)
    s_map = check_map(shadow, "shadow image", shape)
    try:
        max_regions = int(max_regions)
    except (TypeError, ValueError):
        raise InputError(f"max_regions must be an integer, got {max_regions!r}") from None
    if max_regions < 0:
        raise InputError(f"max_regions must be ≥ 0, got {max_regions}")
    wshape = work_shape(shape)
    sx, sy = shape[1] / wshape[1], shape[0] / wshape[0]
    if support is None:
        support_w = np.ones(wshape, dtype=bool)
    else:
        sup = check_map(np.asarray(support, dtype=np.float32), "support mask", shape)
        support_w = _to_work(sup, wshape) > 0.5
        support_w = cv2.erode(support_w.astype(np.uint8), disk(SUPPORT_EROSION)) > 0
    labels_w = None
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != shape:
            raise InputError(f"labels must be an H×W array matching the image, got shape {lab.shape}")
        labels_w = cv2.resize(lab.astype(np.uint8), (wshape[1], wshape[0]),
                              interpolation=cv2.INTER_NEAREST)
    image_w = cv2.resize(img.astype(np.float32), (wshape[1], wshape[0]), interpolation=cv2.INTER_AREA)
    min_area = max(4.0, MIN_AREA_FRACTION * float(support_w.sum()))
    maps = np.stack([_to_work(h_map, wshape), _to_work(s_map, wshape)], axis=2)
    filtered = median_filter(maps, MEDIAN_RADIUS, ctx=ctx)
    specs = []
    for index, kind in enumerate(("highlight", "shadow")):
        specs += _candidates(kind, filtered[:, :, index], support_w, image_w, labels_w,
                             (sx, sy), min_area)
    if max_regions > 0 and not any(s.kind == "shadow" for s in specs):
        specs += _fallback_shadows(filtered[:, :, 1], support_w, image_w, labels_w,
                                   (sx, sy), min_area, ctx)
    return _select(specs, max_regions)


def shading_map(image_w: np.ndarray, support: np.ndarray):
    """Darkness ``1 − Y`` of a working-grid image where its chromaticity is the support's.

    Shading scales a surface's colour, so it keeps its chromaticity
    ``I / ΣI``; pixels farther than :data:`SHADING_CHROMA_TOLERANCE` from
    the support's median chromaticity (eyes, brows, lips, hair strands on a
    coarse skin mask) are another material and are left out.

    Returns
    -------
    darkness : (h, w) float32
        ``1 − Y`` (Rec. 601 luma), in [0, 1].
    same : (h, w) bool
        Support pixels of the support's own material.
    """
    img = np.clip(image_w.astype(np.float32), 0.0, 1.0)
    luma = img @ np.array([0.299, 0.587, 0.114], np.float32)
    total = img.sum(axis=2, keepdims=True)
    chroma = img / np.maximum(total, 1e-4)
    same = support & (total[..., 0] > 0.05)
    if same.sum() < 16:
        return 1.0 - luma, np.zeros_like(support)
    ref = np.median(chroma[same], axis=0)
    same &= np.abs(chroma - ref).max(axis=2) <= SHADING_CHROMA_TOLERANCE
    return (1.0 - luma).astype(np.float32), same


def _fallback_shadows(s_filtered, support_w, image_w, labels_w, scale_xy, min_area, ctx):
    """Shadow regions when ``I_s`` has none on the skin (see :func:`extract_regions`).

    ``I_s`` is the specular part of ``1 − I``, so it only answers where a
    shadow greys the colour; on saturated, evenly tinted skin (the
    astronaut's) it is zero even under the chin.  Then, in order, until one
    step finds a shadow: the skin's shading (its darkness where the colour
    keeps the skin's chromaticity, at least :data:`SHADING_MIN_CONTRAST`
    below the median), and ``I_s`` on the rest of the person (hair,
    clothes: label ids other than background), eroded like the skin.
    """
    if support_w.any():
        darkness, same = shading_map(image_w, support_w)
        if same.sum() >= SHADING_MIN_SUPPORT * support_w.sum():
            comp = median_filter(darkness, MEDIAN_RADIUS, ctx=ctx)
            found = _candidates("shadow", comp, same, image_w, labels_w, scale_xy, min_area,
                                SHADING_MIN_CONTRAST)
            if found:
                return found
    if labels_w is None:
        return []
    person = (labels_w != 0) & ~support_w
    person = cv2.erode(person.astype(np.uint8), disk(SUPPORT_EROSION)) > 0
    if not person.any():
        return []
    area = max(4.0, MIN_AREA_FRACTION * float(person.sum()))
    return _candidates("shadow", s_filtered, person, image_w, labels_w, scale_xy, area)


def add_regions(pvg, specs) -> list:
    """Add extracted regions to ``pvg``, each with ``origin=`` its extracted state.

    Returns
    -------
    list of pvgcl.Region
    """
    added = []
    for spec in specs:
        origin = {"polygon": spec.polygon, "holes": list(spec.holes),
                  "laplacian": spec.laplacian, "opacity": 1.0, "delta": spec.delta}
        added.append(pvg.add_region(spec.polygon, spec.laplacian, kind=spec.kind,
                                    holes=list(spec.holes), delta=spec.delta,
                                    label=spec.label, origin=origin))
    return added
