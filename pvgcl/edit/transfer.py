"""Semantic colour transfer of diffusion-curve boundary colours (paper §7).

For each semantic part present in both portraits (hair to hair, skin to
skin, …), the boundary colours of the curve sides that border the part move
by an optimal-mass-transport (OMT) map from the source's colour distribution
to the reference's (Fu et al. 2019's boundary-colour transfer, which the
paper adopts).  The middle and top levels are kept as they are: the
renderer adds the top level's curve-pixel offsets to the new curve colours,
so the photo's detail on the curves and its light (regions, fields) survive
the transfer.

Choices:

* **Colour space**: CIE L*a*b* (D65), where Euclidean distance is close to
  perceived difference, so the squared-distance cost moves colours to
  perceptually near ones.
* **Distributions**: the colours of the part's *pixels* in each PVG's render
  at a small working size, the pixels grouped by the curve sides' labels
  (:mod:`pvgcl.edit.part_pixels`).  The map is then the pixel-level map a
  raster OMT would find, and it is applied to the curve colours: the base
  level is a diffusion of those, so the render's low frequencies follow
  the map while the top level keeps the photo's detail and the middle level
  its light.  (Curve colours weighted by curve length, the first design,
  over-count outlines: the map then misses the face's broad areas.)
* **Face map**: the face's parts (skin with nose, ears and neck; eyes,
  brows, lips, mouth) all move by one map, from the face region's pixels
  (skin, nose, eyes, brows, lips, mouth: Table 2's face) to the reference's
  (:data:`FACE_LABELS`).  A feature's own few pixels make a poor
  distribution: an eye's white and iris in other proportions than the
  reference's turn it dark, and no seam can open where features meet skin.
  Other parts (hair, cloth, …) have maps of their own.
* **Plan**: exact earth mover's distance (``ot.emd`` of POT) between the two
  distributions, each reduced to at most :data:`MAX_CLUSTERS` weighted
  samples by a Lab grid quantisation (the plan is exact for those; an
  entropic plan would blur the map for no gain at this size).
* **Map**: the plan's barycentric projection moves each source cluster to
  the weighted mean of the reference colours it is sent to, relaxed towards
  the part's mean displacement (:data:`DEVIATION_KEPT`), with
  ``lightness`` (default :data:`LIGHTNESS_SHARE`) of the mean lightness
  shift; a colour moves by the Gaussian-weighted mean of the nearby
  clusters' displacements (:data:`MAP_SIGMA` of the cluster spacing), a
  smooth map, so colours that are close stay close (no bands along a curve).
* **Membership**: a side's label comes from a parser's majority vote, so
  a colour moves by how much it belongs to the part's robust colour model
  (:class:`PartColours`, from its curve colours weighted by curve length):
  the outer side of a hair outline mislabelled "hair" keeps its wall colour.
  Outside the face, a pixel counts in its part's distribution by the same
  membership, so a flat wall a parser took for hair (many pixels, few
  curves) does not cast its colour on the hair.
"""
from __future__ import annotations

import warnings

import cv2
import numpy as np

from .._validate import as_number
from ..errors import InputError
from ..model import HierarchicalPVG
from .part_pixels import part_pixels

#: Most weighted samples per distribution given to the exact OT solver.
MAX_CLUSTERS = 256
#: Samples whose weight (length × membership) is below this share of the
#: largest are left out of a distribution.
MIN_MEMBER_WEIGHT = 1e-3
#: First Lab grid step of the quantisation (doubled until few enough cells).
QUANT_STEP = 2.0
#: Share of each cell's deviation from the part's mean displacement that the
#: map keeps.  Exact transport must send some of the source's mass to every
#: reference colour, beard and eye shadow included, which paints grey or
#: dark patches on shaded skin; halving the deviations keeps the part's mean
#: shift and most of the spread's change without them.
DEVIATION_KEPT = 0.5
#: Share of a part's mean lightness shift that the map applies by default.
#: A portrait's lightness mixes the skin's albedo with the exposure and the
#: light on it, which the transfer is meant to keep (IS-FLIP-ct counts a
#: lightness change as a change of light); hue and chroma move in full.
LIGHTNESS_SHARE = 0.5
#: Fewest working-size pixels a part needs on each side to be transferred.
MIN_PIXELS = 16
#: Width of the map's Gaussian weights, in units of the median distance from
#: a cluster to its nearest neighbour (at least :data:`MIN_SIGMA` Lab units).
MAP_SIGMA = 0.75
MIN_SIGMA = 1.0
#: Robust colour model of a part: MAD → σ, the smallest σ per Lab channel,
#: and the membership radius and fall-off (in σ; see :class:`PartColours`).
MAD_TO_SIGMA = 1.4826
MIN_SPREAD = np.array([5.0, 4.0, 4.0])
MEMBER_RADIUS, MEMBER_FALLOFF = 3.5, 1.5
#: A curve both of whose sides carry a part's label but whose sides differ by
#: more than this (CIE ΔE*ab) runs between two materials: the side farther
#: from the part's colours is outside the part (a parser's border a few
#: pixels off the edge the curve follows: a wall labelled hair beside a hair
#: outline) and keeps its colour.  Edges between strands reach 30-45 on the
#: shared portraits (blonde and dark hair alike), a hair outline against a
#: white wall 45-70.  Only outside the face (:data:`FACE_PARTS`); within it
#: both sides of a shading edge are skin.
SIDE_CONTRAST = 50.0
#: Parts left out unless named: a background's colours are unrelated to the
#: portrait's, and mass transport of a plain wall onto a patterned one (a
#: wall of roses) paints blotches.
UNMOVED_BY_DEFAULT = ("background",)
#: The part that every portrait's PVG has when it has a face.
FACE_PART = "skin"
#: Curve labels whose pixels make the face's distribution (Table 2's face
#: region), and the parts (:func:`part_of`) that move by the face's map.
FACE_LABELS = ("skin", "nose", "eye", "brow", "lip", "mouth")
FACE_PARTS = ("skin", "eye", "brow", "lip", "mouth")
#: Curve labels of one material move by one map, so that where they meet
#: (jaw and neck, nose and cheek) no seam appears; other labels are parts of
#: their own (the mouth's teeth are no lip: a lipstick leaves them white).
PART_GROUPS = {"skin": ("skin", "nose", "ear", "neck")}
_GROUP_OF = {label: group for group, labels in PART_GROUPS.items() for label in labels}


def part_of(label: str) -> str:
    """The transfer part of a curve side label (:data:`PART_GROUPS`)."""
    return _GROUP_OF.get(label, label)


def rgb_to_lab(rgb) -> np.ndarray:
    """(…, 3) sRGB in [0, 1] → CIE L*a*b* (float64)."""
    arr = np.asarray(rgb, np.float32)
    lab = cv2.cvtColor(np.clip(arr, 0, 1).reshape(-1, 1, 3), cv2.COLOR_RGB2Lab)
    return lab.reshape(arr.shape).astype(np.float64)


def lab_to_rgb(lab) -> np.ndarray:
    """(…, 3) CIE L*a*b* → sRGB clipped to [0, 1] (float64)."""
    arr = np.asarray(lab, np.float32)
    rgb = cv2.cvtColor(arr.reshape(-1, 1, 3), cv2.COLOR_Lab2RGB)
    return np.clip(rgb.reshape(arr.shape), 0, 1).astype(np.float64)


def vertex_weights(points) -> np.ndarray:
    """Curve length each vertex stands for: half of each adjacent segment (px)."""
    seg = np.hypot(*np.diff(np.asarray(points, np.float64), axis=0).T)
    w = np.zeros(len(seg) + 1)
    w[:-1] += seg / 2
    w[1:] += seg / 2
    return w


def part_sides(pvg: HierarchicalPVG) -> dict:
    """``part → [(curve index, side), …]``, side 0 left, 1 right (parts by
    :func:`part_of`)."""
    sides: dict = {}
    for i, curve in enumerate(pvg.curves):
        for side, label in enumerate(curve.side_labels):
            if label is not None:
                sides.setdefault(part_of(label), []).append((i, side))
    return sides


def part_distribution(pvg: HierarchicalPVG, sides) -> tuple:
    """Lab colours and curve-length weights of a part's sides.

    The sides of curves in the DC mask I_m stand for the part when there
    are any (their colours are free of illumination), else all sides.
    """
    curves = pvg.curves
    chosen = [(i, s) for i, s in sides if curves[i].in_mask] or list(sides)
    colours, weights = [], []
    for i, s in chosen:
        c = curves[i]
        colours.append(c.left if s == 0 else c.right)
        weights.append(vertex_weights(c.points))
    lab = rgb_to_lab(np.concatenate(colours))
    w = np.concatenate(weights)
    keep = w > 0
    return lab[keep], w[keep]


def weighted_median(values, weights) -> np.ndarray:
    """Per-column weighted median of an (N, K) array."""
    out = np.empty(values.shape[1])
    for k in range(values.shape[1]):
        order = np.argsort(values[:, k])
        cum = np.cumsum(weights[order])
        out[k] = values[order[np.searchsorted(cum, 0.5 * cum[-1])], k]
    return out


class PartColours:
    """A part's robust colour model: weighted median and spread in Lab.

    Parsers label a curve side by the majority of its points, so a long
    outline can carry the part's label on a side that is in fact outside
    the part (a hair outline whose outer side is the wall).  Its colours are
    far from the part's, and :meth:`membership` tells how much a colour
    belongs to the part; edits move a colour by that share, so such a side
    barely moves and nothing leaks over the outline.
    """

    def __init__(self, lab, weights):
        self.centre = weighted_median(lab, weights)
        spread = weighted_median(np.abs(lab - self.centre), weights) * MAD_TO_SIGMA
        self.sigma = np.maximum(spread, MIN_SPREAD)

    def distance(self, lab) -> np.ndarray:
        """Distance of each (N, 3) Lab colour from the part's, in robust σ."""
        return np.sqrt((((lab - self.centre) / self.sigma) ** 2).sum(axis=-1))

    def membership(self, lab) -> np.ndarray:
        """Share in [0, 1] of each (N, 3) Lab colour that belongs to the part:
        1 within :data:`MEMBER_RADIUS` robust σ, a Gaussian fall-off beyond."""
        z = self.distance(lab)
        return np.exp(-0.5 * (np.maximum(z - MEMBER_RADIUS, 0.0) / MEMBER_FALLOFF) ** 2)


def quantise(lab, weights, max_clusters=MAX_CLUSTERS) -> tuple:
    """Weighted samples reduced to at most ``max_clusters``: the weighted
    means and total weights of the occupied cells of a Lab grid, the coarsest
    step needed being found by doubling :data:`QUANT_STEP`."""
    step = QUANT_STEP
    while True:
        cells = np.floor(lab / step).astype(np.int64)
        cells -= cells.min(axis=0)
        span = cells.max(axis=0) + 1
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        occupied = np.bincount(keys) > 0            # a dense count: no sort
        rank = np.cumsum(occupied) - 1
        inverse = rank[keys]
        n = int(rank[-1]) + 1
        if n <= max_clusters:
            break
        step *= 2
    total = np.bincount(inverse, weights=weights, minlength=n)
    centres = np.stack([np.bincount(inverse, weights=weights * lab[:, k], minlength=n)
                        for k in range(3)], axis=1) / total[:, None]
    return centres, total


def omt_displacements(src, src_w, ref, ref_w) -> np.ndarray:
    """Exact OMT plan (squared Lab distance) from one weighted point set to
    another, as the barycentric displacement of every source point."""
    import ot

    a = src_w / src_w.sum()
    b = ref_w / ref_w.sum()
    cost = ot.dist(src, ref, metric="sqeuclidean")
    plan = ot.emd(a, b, cost, numItermax=1_000_000)
    return plan @ ref / a[:, None] - src


def relaxed(displacement, weights, keep=None, lightness=1.0) -> np.ndarray:
    """Displacements pulled towards their weighted mean: each cell's own
    deviation from the mean shift scaled by ``keep`` (:data:`DEVIATION_KEPT`),
    the mean shift's lightness (L*, column 0) by ``lightness``, its hue and
    chroma kept."""
    keep = DEVIATION_KEPT if keep is None else keep
    mean = (displacement * weights[:, None]).sum(0) / weights.sum()
    out = mean + keep * (displacement - mean)
    out[:, 0] -= (1.0 - lightness) * mean[0]
    return out


def smooth_map(centres, displacement, weights):
    """The colour map ``c ↦ c + Δ(c)``: Gaussian-weighted cluster displacements."""
    if len(centres) > 1:
        d2 = ((centres[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
        np.fill_diagonal(d2, np.inf)
        spacing = float(np.median(np.sqrt(d2.min(axis=1))))
    else:
        spacing = 0.0
    sigma = max(MIN_SIGMA, MAP_SIGMA * spacing)

    centre_norms = (centres ** 2).sum(1)

    def apply(lab):
        d2 = np.maximum((lab ** 2).sum(1)[:, None] + centre_norms[None, :] - 2 * lab @ centres.T,
                        0.0)
        logits = np.log(weights)[None, :] - d2 / (2 * sigma ** 2)
        logits -= logits.max(axis=1, keepdims=True)
        g = np.exp(logits)
        return lab + (g @ displacement) / g.sum(axis=1, keepdims=True)

    return apply


def _as_reference(reference, vectorizer) -> HierarchicalPVG:
    if isinstance(reference, HierarchicalPVG):
        return reference
    from ..io.images import read_image
    from ..vectorization.parsing import locate_face

    image = read_image(reference)
    if locate_face(image) is None:
        raise InputError("the reference image has no face: no face was found in it")
    if vectorizer is None:
        from ..vectorization import Vectorizer
        vectorizer = Vectorizer()
    return vectorizer.run(image)


def _chosen_parts(parts, source_sides, reference_sides) -> list:
    if parts is None:
        wanted = [p for p in source_sides if p not in UNMOVED_BY_DEFAULT]
    elif isinstance(parts, str):
        wanted = [p.strip() for p in parts.split(",") if p.strip()]
    else:
        wanted = [str(p) for p in parts]
    chosen = []
    for part in dict.fromkeys(part_of(p) for p in wanted):
        missing = [name for name, sides in (("the input", source_sides),
                                            ("the reference", reference_sides))
                   if part not in sides]
        if missing:
            warnings.warn(f"part {part!r} is absent from {' and '.join(missing)}; skipped",
                          stacklevel=3)
        else:
            chosen.append(part)
    return chosen


def _share(value, name: str) -> float:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise InputError(f"{name} must be a number in [0, 1], got {value!r}") from None
    return as_number(value, name, 0.0, 1.0)


def lightness_shares(lightness):
    """``part -> share`` of the mean lightness shift, from a number (every
    part), a dict ``{part: share}`` or a string (``"0.7"``, or
    ``"hair=1,skin=0.3"``); parts not named take :data:`LIGHTNESS_SHARE`.
    Raises :class:`InputError` naming the entry that cannot be read."""
    if isinstance(lightness, str) and "=" in lightness:
        entries = {}
        for item in (i.strip() for i in lightness.split(",")):
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise InputError(f"lightness {item!r}: expected PART=SHARE, e.g. hair=1")
            entries[name.strip()] = value.strip()
        lightness = entries
    if not isinstance(lightness, dict):
        share = _share(lightness, "lightness")
        return lambda part: share
    shares = {part_of(str(p)): _share(v, f"lightness of {p!r}") for p, v in lightness.items()}
    return lambda part: shares.get(part_of(part), LIGHTNESS_SHARE)


def transfer_colors(pvg: HierarchicalPVG, reference, parts=None, strength=1.0,
                    vectorizer=None, lightness=LIGHTNESS_SHARE, device=None) -> HierarchicalPVG:
    """Semantic colour transfer from a reference portrait (see the module).

    Parameters
    ----------
    pvg : HierarchicalPVG
        The portrait to recolour; left untouched.
    reference : HierarchicalPVG, path or (H, W, 3) array
        The colour reference: a PVG, or an image, which is vectorized first
        (with ``vectorizer``, default a new :class:`~pvgcl.vectorization.Vectorizer`
        with default settings, as ``pvgcl vectorize`` uses).
    parts : iterable of str or comma-separated str, optional
        The semantic parts (curve side labels: ``"hair"``, ``"skin"``,
        ``"lip"``, ``"eye"``, ``"brow"``, ``"background"``, …) to transfer;
        default every part of ``pvg`` but the background
        (:data:`UNMOVED_BY_DEFAULT`).  ``"skin"`` covers nose, ears and
        neck (:data:`PART_GROUPS`; naming a member names its group).  A part absent from either PVG, or with fewer
        than :data:`MIN_PIXELS` pixels at the working size, is skipped with
        a warning.
    strength : float in [0, 1]
        Blend of each boundary colour from the original (0, exactly) to the
        transferred colour (1), linearly in RGB.
    vectorizer : Vectorizer, optional
        Used only when ``reference`` is an image.
    lightness : float in [0, 1], dict or str, optional
        Share of each part's mean lightness (L*) shift applied: 0 keeps the
        input's mean lightness, 1 takes the reference's; hue and chroma
        always move in full.  One number for every part, or per part: a
        dict ``{part: share}`` or a string ``"hair=1,skin=0.3"``, the parts
        not named taking :data:`LIGHTNESS_SHARE` (the default for all).
        Naming a member of a group (:data:`PART_GROUPS`) names its group.
    device : optional
        Device of the working-size renders (see :func:`pvgcl.device.get_context`).

    Returns
    -------
    HierarchicalPVG
        A copy with new curve colours; regions and fields are the input's.

    Raises
    ------
    InputError
        If ``strength`` or a lightness share is not in [0, 1], ``lightness``
        names no part in a form that can be read, or the reference
        has no face (an image in which no face is found, or a PVG none of
        whose curves borders skin).
    """
    strength = as_number(strength, "strength", 0.0, 1.0)
    share_of = lightness_shares(lightness)
    ref = _as_reference(reference, vectorizer)
    source_sides, reference_sides = part_sides(pvg), part_sides(ref)
    if FACE_PART not in reference_sides:
        raise InputError("the reference has no face: none of its curves borders skin")
    out = pvg.copy()
    if strength == 0.0:
        return out
    chosen = _chosen_parts(parts, source_sides, reference_sides)
    if not chosen:
        return out
    source_pixels, reference_pixels = part_pixels(pvg, device), part_pixels(ref, device)
    maps: dict = {}
    for part in chosen:
        face = part in FACE_PARTS
        labels = FACE_LABELS if face else PART_GROUPS.get(part, (part,))
        model = part_model(pvg, source_sides[part])
        share = share_of(part)
        key = (labels, share)
        if key not in maps:
            # A part other than the face counts its pixels by their membership
            # of its curve colours' model: a wall a parser took for hair
            # covers many pixels but carries few curves.
            models = (None, None) if face else (model, part_model(ref, reference_sides[part]))
            maps[key] = pixel_map(_pixels_of(source_pixels, labels),
                                  _pixels_of(reference_pixels, labels), share, *models)
        if maps[key] is None:
            warnings.warn(f"part {part!r} covers too few pixels to transfer; skipped",
                          stacklevel=2)
            continue
        move_sides(out.curves, source_sides[part], maps[key], model, strength,
                   one_part_edges=not face)
    return out


def outside_vertices(sides, lab, model) -> np.ndarray:
    """Which vertices of ``sides`` lie outside the part though labelled with
    it: on a curve both of whose sides are in ``sides``, where the sides
    differ by more than :data:`SIDE_CONTRAST`, the side farther from the
    part's colours (``model``).

    Parameters
    ----------
    sides : list of ((curve index, side), vertex count)
    lab : (N, 3) array
        The sides' Lab colours, concatenated in the order of ``sides``.
    model : PartColours

    Returns
    -------
    (N,) bool ndarray
    """
    start = np.cumsum([0] + [count for _, count in sides])
    at = {key: k for k, (key, _) in enumerate(sides)}
    outside = np.zeros(len(lab), bool)
    pairs = [(k, at[(i, 1)]) for k, ((i, side), _) in enumerate(sides)
             if side == 0 and (i, 1) in at]
    if not pairs:
        return outside
    left, right = (np.concatenate([np.arange(start[k], start[k + 1]) for k in column])
                   for column in zip(*pairs))
    apart = np.linalg.norm(lab[left] - lab[right], axis=1) > SIDE_CONTRAST
    farther = model.distance(lab[left]) > model.distance(lab[right])
    outside[left[apart & farther]] = True
    outside[right[apart & ~farther]] = True
    return outside


def _member_pixels(lab, model) -> tuple:
    """Lab pixels and their weights: 1, or their membership of ``model``
    (:class:`PartColours`) above :data:`MIN_MEMBER_WEIGHT`."""
    if model is None:
        return lab, np.ones(len(lab))
    w = model.membership(lab)
    keep = w > MIN_MEMBER_WEIGHT * max(float(w.max()), 1e-12)
    return lab[keep], w[keep]


def _pixels_of(pixels: dict, labels) -> np.ndarray:
    chosen = [pixels[label] for label in labels if label in pixels]
    return np.concatenate(chosen) if chosen else np.zeros((0, 3))


def pixel_map(source, reference, lightness=LIGHTNESS_SHARE, source_model=None,
              reference_model=None):
    """The smooth Lab colour map of one part from its pixels to the
    reference's (exact OMT of the quantised distributions, relaxed), or None
    if either has fewer than :data:`MIN_PIXELS` pixels.

    Parameters
    ----------
    source, reference : (N, 3) and (M, 3) array_like
        sRGB pixels in [0, 1].
    lightness : float
        Share of the mean lightness shift applied (:func:`relaxed`).
    source_model, reference_model : PartColours, optional
        Weigh each side's pixels by their membership of its model (pixels
        below :data:`MIN_MEMBER_WEIGHT` left out); default weight 1.

    Returns
    -------
    callable or None
        ``map(lab) -> lab`` on (K, 3) Lab colours.
    """
    if len(source) < MIN_PIXELS or len(reference) < MIN_PIXELS:
        return None
    src, src_w = _member_pixels(rgb_to_lab(source), source_model)
    dst, dst_w = _member_pixels(rgb_to_lab(reference), reference_model)
    if len(src) < MIN_PIXELS or len(dst) < MIN_PIXELS:
        return None
    src, src_w = quantise(src, src_w)
    dst, dst_w = quantise(dst, dst_w)
    shift = relaxed(omt_displacements(src, src_w, dst, dst_w), src_w, lightness=lightness)
    return smooth_map(src, shift, src_w)


def part_model(pvg, sides) -> PartColours:
    """The robust colour model of a part's curve colours weighted by curve length."""
    return PartColours(*part_distribution(pvg, sides))


def move_sides(curves, sides, colour_map, model, strength=1.0, one_part_edges=False) -> None:
    """Apply a Lab colour map to curve sides, each colour by its membership
    of the part (``model``, :class:`PartColours`) times ``strength``.  All
    the sides' colours are mapped in one batch.  With ``one_part_edges``,
    the vertices of :func:`outside_vertices` keep their colours."""
    olds = [curves[i].left if side == 0 else curves[i].right for i, side in sides]
    old = np.concatenate(olds)
    lab = rgb_to_lab(old)
    mapped = lab_to_rgb(colour_map(lab))
    share = strength * model.membership(lab)
    if one_part_edges:
        share[outside_vertices(list(zip(sides, map(len, olds))), lab, model)] = 0.0
    share = share[:, None]
    new = np.clip(old + share * (mapped - old), 0, 1)
    updates: dict = {}
    start = 0
    for (i, side), part in zip(sides, olds):
        updates.setdefault(i, {})["left" if side == 0 else "right"] = new[start:start + len(part)]
        start += len(part)
    for i, colours in updates.items():
        curves[i].set_colors(**colours)
