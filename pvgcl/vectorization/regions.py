"""Stage 5: highlight and shadow lights (hPR, sPR; paper §5.1).

Each region stands for one light of the photo, fitted as a soft light
(:mod:`pvgcl.light`: a polygon, a falloff σ and a peak amplitude), so that
removing it gives the light-free skin beneath, scaling it scales that light
and moving it moves it.  On a working grid of :data:`WORK_SIDE` pixels on the
longer side (lights are smooth; tracing at full resolution would only add
vertices and time):

1. **Support**: the hull of the skin less the parts that are never skin
   (:data:`NOT_SKIN`), then only the pixels that are skin under some light
   (:func:`~.skin_light.same_material`), less the clipped ones (two channels
   at :data:`CLIP_LEVEL`: their light is unknown; bright skin often clips
   its red alone, which still shows its light in green and blue).
2. **Light layers** (:mod:`.skin_light`): the light-free skin ``B``, a
   robust large-scale mean of the skin; highlights are the added white
   (:func:`~.skin_light.added_white`), shadows the rest against its own
   light-free mean.  Both median filtered (skin texture is not light).
3. **Blobs**, greedily: the strongest left in a layer (the largest
   difference of Gaussians over position and :data:`BLOB_SCALES`) is fitted,
   its light taken out of the layer, and so on.
4. **Fit** per blob (least squares, on the support near the blob): the
   polygon is a level set of the blob at a share of its peak among
   :data:`LEVELS` or a disc of :data:`DISC_RADII`, the falloff σ a multiple
   of the blob's scale among :data:`FEATHERS`; for each pair the best
   amplitude is solved in closed form, and the pair with the smallest
   residual wins.  Highlights that overlap are then refitted together
   (:func:`_refit_jointly`).  A highlight's amplitude is per channel: the colour of the
   image's change beneath it (a shine, white light added in linear light,
   raises sRGB's darker channels more), kept near grey (the illuminant)
   within :data:`MAX_CHROMA`; a shadow's is ``−s · B̄``
   (``B̄`` the skin colour beneath, ``s`` the fitted darkening), since
   shading scales each channel of the albedo in proportion.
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
from .._validate import check_map
from ..channels import channel_range
from ..filters import disk, median_filter
from ..labels import ACCESSORIES, FEATURES, L_EAR, NECK, NOSE, R_EAR, SKIN
from ..light import soft_profile
from .light_fit import (MAX_CHROMA, MAX_SHADE, amplitude_fit, fit_area,
                        nonnegative_least_squares)
from .skin_light import (BROAD_SCALE, CORE_LEVEL, LUMA, MIN_CONTRAST, added_white, blur,
                         bounded_amplitude, bounded_shade, face_hull, light_free,
                         normalized_blur, same_material, shadow_support)

#: The paper keeps "no more than ten" middle-level PRs so a user can edit them.
MAX_REGIONS = 10
#: Longer side of the grid the lights are fitted on, in pixels.
WORK_SIDE = 128
#: Median filter radius of the light layers on the working grid.
MEDIAN_RADIUS = 1
#: Shadow blobs' threshold at least, in relative darkening (highlights':
#: :data:`~.skin_light.MIN_CONTRAST` colour units).
MIN_SHADE = 0.04
#: Lights smaller than this fraction of the support (their profile's sum, in
#: pixels) are specks: taken out of the layer, not kept.
MIN_AREA_FRACTION = 0.003
#: Scales σ (working-grid pixels) of the blob search, and the ratio k of the
#: difference of Gaussians G_σ − G_kσ; a Gaussian blob of amplitude a gives
#: at most DOG_SHARE·a (at σ = its size / √k).
BLOB_SCALES = (1.2, 1.7, 2.4, 3.4, 4.8, 6.8, 9.6)
DOG_RATIO = 1.6
DOG_SHARE = 0.23
#: Candidate outlines: level sets at these shares from a blob's surroundings
#: to its peak, within MAX_EXTENT scales of its centre, and discs of these radii.
LEVELS = (0.35, 0.6)
MAX_EXTENT = 2.5
DISC_RADII = (0.7, 1.2)
#: Candidate falloffs σ, in units of the blob's scale.
FEATHERS = (0.4, 0.7, 1.0)
#: A highlight's falloff σ is at least this share of its outline's minor
#: semi-axis: a shine is a lobe, a bell, and a wide outline with a narrow
#: falloff renders a plateau with a rim (a sticker).  A shadow may be a
#: plateau with a soft rim (a cast shadow and its penumbra).
BELL_SHARE = 0.6
#: Weight of the pixels off the skin near a blob, where a light must not show.
SPILL_WEIGHT = 0.5
#: A blob's fit sees the support within this many scales of its centre.
FIT_REACH = 3.0
#: A pixel whose middle channel is at least this bright is clipped (its
#: light unknown): such pixels are left out of the fits.
CLIP_LEVEL = 0.97
#: Vertices of an extracted light's elliptic outline.
ELLIPSE_VERTICES = 24
#: The support is eroded by this many working-grid pixels: parsing borders
#: bleed hair, lashes and background into the skin.
SUPPORT_EROSION = 1
#: CelebAMask-HQ parts that are never skin (eyeglasses, eyes, brows, mouth,
#: lips, hat, earring, necklace): taken out of the support's hull.
NOT_SKIN = FEATURES + ACCESSORIES
#: Blobs fitted per kind at most (the strongest by mass).
MAX_CANDIDATES = 10
#: A blob found again in a kept light's core, with a falloff within this
#: factor of its σ, is that light: the greedy fit took out too little of it
#: the first time (a light at the support's edge), and its amplitudes add.
SAME_SIGMA = 1.5
#: After the greedy fit, a highlight whose jointly refitted peak (luma) falls
#: below this share of the blob floor is no light: dropped.
MIN_REFIT_SHARE = 0.5
#: CelebAMask-HQ parts a region may be named after (the ids of the support).
PART_NAMES = {SKIN: "skin", NOSE: "nose", L_EAR: "ear", R_EAR: "ear",
              NECK: "neck"}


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


def work_shape(shape) -> tuple:
    """``(h, w)`` of the working grid for an image of ``shape`` (never upsampled)."""
    height, width = shape[:2]
    factor = min(1.0, WORK_SIDE / max(height, width))
    return max(1, round(height * factor)), max(1, round(width * factor))


def _ellipse_polygon(binary):
    """The ellipse of the same area, centre and second moments as ``binary``,
    as an :data:`ELLIPSE_VERTICES`-gon, or None when it is a speck.

    A light's own profile is a blob; the level set it is measured from is
    cut by the support's edges (hairline, brows, jaw), and an outline that
    followed them would move with the light as a bar or a sticker."""
    moments = cv2.moments(binary.astype(np.uint8), binaryImage=True)
    area = moments["m00"]
    if area < 3:
        return None
    cx, cy = moments["m10"] / area, moments["m01"] / area
    cov = np.array([[moments["mu20"], moments["mu11"]], [moments["mu11"], moments["mu02"]]]) / area
    values, vectors = np.linalg.eigh(cov)
    # a uniform ellipse of semi-axes a, b has variances a²/4, b²/4
    axes = 2.0 * np.sqrt(np.maximum(values, 0.25))
    t = np.linspace(0, 2 * np.pi, ELLIPSE_VERTICES, endpoint=False)
    local = np.stack([axes[0] * np.cos(t), axes[1] * np.sin(t)], axis=1)
    return local @ vectors.T + np.array([cx, cy])


def _fit_blob(kind, smooth, centre, scale, data, base, support):
    """The best soft light for the blob at ``centre`` of scale ``scale``
    (step 4): ``(polygon, σ, amplitude, profile)`` in working-grid units, or None.

    ``smooth`` is the layer smoothed at the blob's scale, ``data`` the (h, w, 3)
    change the light must explain (``I − B``).  All candidates are fitted on
    the same area (the support within :data:`FIT_REACH` scales of the
    centre), so their residuals compare: level sets of the blob and discs,
    each with falloffs in :data:`FEATHERS` times the blob's scale."""
    wshape = smooth.shape
    distance2 = _squared_distance(centre, wshape)
    # off the skin the data are zero at a lower weight: a light there would
    # show on hair, eyes or background, where the photo has none of it
    near = distance2 <= (FIT_REACH * scale) ** 2
    weight = np.where(near, np.where(support, np.float32(1.0), np.float32(SPILL_WEIGHT)),
                      np.float32(0.0))
    area = fit_area(data, weight)
    if area is None:
        return None
    best = None
    for polygon in _blob_polygons(smooth, centre, scale, support, distance2):
        narrowest = BELL_SHARE * _minor_semi_axis(polygon) if kind == "highlight" else 0.0
        for factor in FEATHERS:
            sigma = max(0.8, factor * scale)
            if sigma < narrowest:
                continue
            prof = soft_profile(polygon, (), sigma, 1.0, wshape)
            fit = None if prof is None else amplitude_fit(kind, prof, area, base)
            if fit is not None and (best is None or fit[1] < best[1]):
                best = (polygon, fit[1], sigma, fit[0], prof)
    if best is None:
        return None
    polygon, _, sigma, amplitude, prof = best
    return polygon, sigma, amplitude, prof


def _minor_semi_axis(polygon):
    """The minor semi-axis of an outline sampled evenly on an ellipse (the
    vertices of an ellipse of semi-axis a have variance a²/2 along it)."""
    d = polygon - polygon.mean(axis=0)
    n = len(polygon) - 1                    # np.cov's unbiased normalisation
    a, b, c = (d[:, 0] @ d[:, 0]) / n, (d[:, 0] @ d[:, 1]) / n, (d[:, 1] @ d[:, 1]) / n
    smallest = 0.5 * (a + c) - np.hypot(0.5 * (a - c), b)   # of the 2×2 covariance
    return float(np.sqrt(2.0 * max(smallest, 0.0)))


def _blob_polygons(smooth, centre, scale, support, distance2):
    """Candidate outlines of a blob: the level sets of ``smooth`` at
    :data:`LEVELS` of the way from its surroundings to its peak (the part
    holding the centre, within :data:`MAX_EXTENT` scales of it), and discs
    of :data:`DISC_RADII` scales.  ``distance2``: each pixel's squared
    distance to the centre (:func:`_squared_distance`)."""
    cy, cx = centre
    near = distance2 <= (MAX_EXTENT * scale) ** 2
    ring = near & ~(distance2 <= (0.8 * MAX_EXTENT * scale) ** 2) & support
    low = float(np.median(smooth[ring])) if ring.any() else 0.0
    peak = float(smooth[cy, cx])
    out = []
    for share in LEVELS:
        binary = (near & (smooth >= low + share * (peak - low))).astype(np.uint8)
        _, lab = cv2.connectedComponents(binary, connectivity=8)
        if lab[cy, cx] == 0:
            continue
        polygon = _ellipse_polygon(lab == lab[cy, cx])
        if polygon is not None:
            out.append(polygon)
    t = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    for radius in DISC_RADII:
        out.append(np.c_[cx + radius * scale * np.cos(t), cy + radius * scale * np.sin(t)])
    return out


def _squared_distance(centre, shape) -> np.ndarray:
    """(h, w) int: each pixel's squared distance to ``centre`` (row, col)."""
    cy, cx = centre
    return (np.arange(shape[0])[:, None] - cy) ** 2 + (np.arange(shape[1])[None, :] - cx) ** 2


def _disc_area(centre, radius, support):
    """The support within ``radius`` pixels of ``centre`` (row, col), as float32 weights."""
    return ((_squared_distance(centre, support.shape) <= radius ** 2) & support).astype(np.float32)


def _layer(kind, data, luma_base):
    """The light layer of ``data`` (``I − B`` or what is left of it): the
    added luma for highlights, the relative darkening for shadows."""
    luma = data @ LUMA
    return (luma if kind == "highlight" else -luma / luma_base).astype(np.float32)


def _candidates(kind, data, base, support, labels_w, scale_xy, min_area, colour=None,
                bright=None):
    """The fitted lights of one kind on the working grid, as RegionSpecs.

    ``colour`` (h, w, 3), optional: the change of the image whose colour a
    light takes (:func:`_light_colour`); without it the data's.  ``bright``
    (h, w, 3), optional: the photo's luma, headroom and excess over the
    light-free skin, which bound a light's amplitude (:func:`~.skin_light.bounded_amplitude`).

    Greedy: the strongest blob left in the layer (the largest difference of
    Gaussians over positions and :data:`BLOB_SCALES`, which for a Gaussian
    light of any size is the same share of its amplitude) is fitted, its
    light taken out of the data, and so on, until no blob reaches the floor."""
    data = data * support[..., None].astype(np.float32)      # no light off the skin
    layer0 = _layer(kind, data, 1.0) if kind == "highlight" else None
    luma_base = np.maximum(base @ LUMA, 1e-3)
    floor = MIN_CONTRAST if kind == "highlight" else MIN_SHADE
    sx, sy = scale_xy
    kept = []
    for _ in range(MAX_CANDIDATES):
        blob = _strongest_blob(_layer(kind, data, luma_base), support)
        if blob is None or blob[0] < floor:
            break
        _, centre, scale, smooth = blob
        fit = _fit_blob(kind, smooth, centre, scale, data, base, support)
        if fit is None:
            support = support & ~_disc_area(centre, scale, support).astype(bool)
            continue
        polygon, sigma, amplitude, (y0, x0, m) = fit
        area = float(cv2.contourArea(polygon.astype(np.float32)))
        window = (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1]))
        data[window] -= m[..., None] * amplitude.astype(np.float32)
        data[window] *= support[window][..., None]
        if float(m.sum()) < min_area:
            continue                      # a speck: taken out, not kept
        if colour is not None:
            amplitude = _light_colour(amplitude, m, colour[window], support[window])
        if bright is not None:
            amplitude = bounded_amplitude(amplitude, m, bright[window], support[window])
            if float(amplitude @ LUMA) <= 0:
                continue
        same = next((k for k in kept if _same_light(k, centre, sigma)), None)
        if same is not None:              # found again: the first fit fell short
            _merge(same, amplitude, kind, base, bright, support, sx * sy)
            continue
        inside = np.zeros(support.shape, np.uint8)
        cv2.fillPoly(inside, [np.rint(polygon).astype(np.int32)], 1)
        spec = RegionSpec(
            kind=kind, polygon=_to_image(polygon, sx, sy), holes=[], amplitude=amplitude,
            feather=float(sigma * np.sqrt(sx * sy)), area=area * sx * sy,
            mass=_light_mass(amplitude, m, sx * sy),
            label=_part_label(labels_w, inside > 0))
        kept.append((spec, m, window, sigma))
    if layer0 is not None and kept:
        kept = _refit_jointly(kept, layer0, support, bright, sx * sy, MIN_REFIT_SHARE * floor)
    return [k[0] for k in kept]


def _refit_jointly(kept, layer, support, bright, pixel_area, min_peak):
    """The kept highlights, those that overlap another refitted together.

    Added white light is additive, so the highlight layer (``layer``, h×w,
    the added white before any light was taken out) is the sum of the lights
    on the unlit skin's level: one non-negative factor per light and a
    constant, by least squares on the support where those lights reach.  A
    light that overlaps no other keeps its own fit.  The greedy fit measured each
    light against a constant of its own neighbourhood, after the lights
    fitted before it were taken out, so where lights overlap it gave the
    first too much and the next too little (a broad light under a small
    bright one came out weak or not at all).  Each light is then bounded
    again by what the photo shows (:func:`~.skin_light.bounded_amplitude`);
    one whose peak falls below ``min_peak`` (luma) is dropped.

    Parameters
    ----------
    kept : list of (RegionSpec, m, window, σ)
    layer : (h, w) float32
    support : (h, w) bool
    bright : (h, w, 3) float32 or None
        As :func:`_candidates` takes it.
    pixel_area : float
        Input pixels per working-grid pixel (the mass's unit).
    min_peak : float

    Returns
    -------
    list of (RegionSpec, m, window, σ)
    """
    profiles = []
    for spec, m, window, _ in kept:
        full = np.zeros(support.shape, np.float32)
        full[window] = m * float(spec.amplitude @ LUMA)
        profiles.append(full)
    seen = [support & (np.abs(p) > 0) for p in profiles]
    # a light that overlaps no other keeps its own fit (factor 1)
    alone = [not any((a & b).any() for j, b in enumerate(seen) if j != i)
             for i, a in enumerate(seen)]
    joint = [i for i, lone in enumerate(alone) if not lone]
    factors = np.ones(len(kept))
    if joint:
        reach = np.any([seen[i] for i in joint], axis=0)
        design = np.stack([profiles[i][reach] for i in joint], axis=1).astype(np.float64)
        data = layer[reach].astype(np.float64)
        # the constant may take either sign: centring design and data takes it out
        factors[joint] = nonnegative_least_squares(design - design.mean(axis=0),
                                                   data - data.mean())
    out = []
    for item, factor in zip(kept, factors):
        spec, m, window, _ = item
        amplitude = spec.amplitude * float(factor)
        if bright is not None:
            amplitude = bounded_amplitude(amplitude, m, bright[window], support[window])
        if float(amplitude @ LUMA) < min_peak:
            continue
        spec.amplitude = amplitude
        spec.mass = _light_mass(amplitude, m, pixel_area)
        out.append(item)
    return out


def _light_mass(amplitude, m, pixel_area) -> float:
    """A light's ranking score ``Σ |g|`` (:attr:`RegionSpec.mass`): its mean
    channel amplitude times the sum of its profile ``m`` (working grid), in
    input pixels (``pixel_area`` of them per working-grid pixel)."""
    return float(np.abs(amplitude).mean() * m.sum()) * pixel_area


def _same_light(kept, centre, sigma):
    """Whether a blob at ``centre`` (row, col) fitted with falloff ``sigma``
    is the light ``kept`` (its spec, profile, window and σ) found again:
    its centre in the kept light's core and its σ within :data:`SAME_SIGMA`."""
    _, m, (rows, cols), kept_sigma = kept
    r, c = centre[0] - rows.start, centre[1] - cols.start
    inside = 0 <= r < m.shape[0] and 0 <= c < m.shape[1] and m[r, c] >= CORE_LEVEL
    return inside and 1 / SAME_SIGMA <= sigma / kept_sigma <= SAME_SIGMA


def _merge(kept, amplitude, kind, base, bright, support, pixel_area):
    """Add ``amplitude`` to the kept light, bounded as one light is."""
    spec, m, window, _ = kept
    total = spec.amplitude + amplitude
    if kind == "highlight" and bright is not None:
        total = bounded_amplitude(total, m, bright[window], support[window])
    elif kind == "shadow":
        total = bounded_shade(total, m, base[window], support[window], MAX_SHADE)
    spec.amplitude = total
    spec.mass = _light_mass(total, m, pixel_area)


def _light_colour(amplitude, m, change, support):
    """``amplitude`` with the colour of ``change`` (h, w, 3) beneath the
    profile ``m`` (h, w; least squares per channel on ``support``), its
    luma kept and its channels within :data:`MAX_CHROMA` of their mean.

    A shine on skin is white light added in linear light; in sRGB it raises
    the darker channels (blue, green) more than the brighter red, so taking
    out the same amount in every channel leaves a grey patch."""
    w = m * support
    norm = float((w * m).sum())
    if norm <= 1e-9:
        return amplitude
    fit = np.einsum("ij,ijc->c", w, change) / norm
    mean = float(fit.mean())
    if mean <= 0:
        return amplitude
    ratio = 1 + np.clip(fit / mean - 1, -MAX_CHROMA, MAX_CHROMA)
    return amplitude * ratio * float(amplitude @ LUMA) / float((amplitude * ratio) @ LUMA)


def _strongest_blob(layer, support):
    """``(amplitude estimate, (row, col), scale, layer smoothed at it)`` of the
    strongest blob of ``layer`` on the support, or None.

    The layer is filled off the support by its normalised Gaussian mean (so
    the support's edge is no blob), then differences of Gaussians
    ``G_σ − G_{kσ}`` are taken at each scale σ of :data:`BLOB_SCALES`; a
    Gaussian blob of size s and amplitude a peaks at σ ≈ s/√k with
    ``DOG_SHARE·a``."""
    weight = support.astype(np.float32)
    filled = np.where(support, layer, normalized_blur(layer[..., None], weight, 4.0)[..., 0])
    filled = filled.astype(np.float32)
    blurs = {}

    def blurred(sigma):
        if sigma not in blurs:
            blurs[sigma] = blur(filled, sigma)
        return blurs[sigma]

    best = None
    for sigma in BLOB_SCALES:
        dog = np.where(support, blurred(sigma) - blurred(sigma * DOG_RATIO), -np.inf)
        at = np.unravel_index(int(np.argmax(dog)), dog.shape)
        if best is None or dog[at] > best[0]:
            best = (float(dog[at]), at, sigma, blurred(sigma))
    if best is None or not np.isfinite(best[0]):
        return None
    response, at, sigma, smooth = best
    return response / DOG_SHARE, at, sigma * np.sqrt(DOG_RATIO), smooth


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
    if img.ndim != 3 or img.shape[2] != 3 or img.size == 0:
        raise InputError(f"image must be a non-empty H×W×3 array, got shape {img.shape}")
    if img.dtype.kind not in "fui":
        raise InputError("image must be a finite real array")
    # NaN propagates through the minimum and maximum, and an infinity is one
    lo, hi = channel_range(img)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise InputError("image must be a finite real array")
    if img.dtype != np.float32 or lo.min() < 0 or hi.max() > 1:
        img = np.clip(img.astype(np.float32), 0, 1)
    shape = img.shape[:2]
    if support is not None:
        support = check_map(support, "support mask", shape) > 0.5
    if labels is not None:
        check_map(labels, "labels", shape)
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
    image_w = cv2.resize(img, (wshape[1], wshape[0]), interpolation=cv2.INTER_AREA)
    if support is None:
        support_w = np.ones(wshape, dtype=bool)
    else:
        sup = cv2.resize(support.astype(np.float32), (wshape[1], wshape[0]),
                         interpolation=cv2.INTER_AREA) > 0.5
        support_w = face_hull(sup) > 0
    labels_w = None
    if labels is not None:
        labels_w = cv2.resize(np.asarray(labels).astype(np.uint8), (wshape[1], wshape[0]),
                              interpolation=cv2.INTER_NEAREST)
        support_w &= ~np.isin(labels_w, NOT_SKIN)
    support_w = cv2.erode(support_w.astype(np.uint8), disk(SUPPORT_EROSION)) > 0
    if max_regions == 0 or support_w.sum() < 16:
        return []
    base = light_free(image_w, support_w)
    skin = same_material(image_w, base, support_w)
    if skin.sum() >= 16:
        support_w = skin
        base = light_free(image_w, support_w)
    # two clipped channels hide how much light fell there: fit around them
    clipped = cv2.dilate((np.median(image_w, axis=2) >= CLIP_LEVEL).astype(np.uint8), disk(1)) > 0
    if (support_w & ~clipped).sum() >= 16:
        support_w = support_w & ~clipped
    # skin texture is not light
    smooth = median_filter(image_w, MEDIAN_RADIUS, ctx=ctx)
    broad = light_free(image_w, support_w, BROAD_SCALE)
    white = added_white(smooth, broad, support_w)
    diffuse = smooth - white[..., None]
    diffuse_base = light_free(diffuse, support_w)
    min_area = max(4.0, MIN_AREA_FRACTION * float(support_w.sum()))
    specs = _candidates("highlight", np.repeat(white[..., None], 3, axis=2), base, support_w,
                        labels_w, (sx, sy), min_area, colour=smooth - base,
                        bright=np.stack([smooth @ LUMA, 1.0 - np.median(smooth, axis=2),
                                         (smooth - base) @ LUMA], axis=2))
    shade_support = shadow_support(support_w, labels_w, NECK)
    if shade_support.sum() >= 16:
        specs += _candidates("shadow", diffuse - diffuse_base, diffuse_base, shade_support,
                             labels_w, (sx, sy), min_area)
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
