"""Diffusion curves of a portrait: the pieces, their colours and the PVG's curves.

:func:`extract_curves` traces the probability edges (:mod:`.tracing`), drops
short chains and splits each at the changes of its DC-mask membership (the
paper uses ``I_e`` for geometry edits and ``I_e ∩ I_m`` for colour and light
edits, so ``in_mask`` must be exact per curve), keeps the strongest within a
length budget (:mod:`.selection`), samples the boundary colours
(:mod:`.sides`), simplifies geometry and colours together
(:mod:`.simplification`) and labels each curve from the parsing map.
:func:`add_curves` puts the :class:`CurveSpec` list into a PVG.

Coordinates are the model's: point ``(x, y) = (col, row)``; the left side of
a curve is along ``(dy, −dx)`` walking from its first vertex to its last.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ...errors import InputError
from .selection import (LENGTH_BUDGET, CurveLabels, Piece, curve_labels, default_min_length,
                        face_saliency, select)
from .sides import gradient_magnitude, side_colors_many, side_reach
from .simplification import COLOR_TOLERANCE, GEOMETRY_TOLERANCE, simplify, simplify_many
from .tracing import chain_length, chain_lengths, trace_chains

#: Chains shorter than the minimum by more than this (pixels) by
#: :func:`chain_lengths` are dropped before their exact length is taken.
LENGTH_MARGIN = 1e-6
#: A curve point is in the DC mask when I_m exceeds this within MASK_REACH px.
MASK_LEVEL = 0.05
MASK_REACH = 2
#: Mask runs shorter than this (pixels) merge into their neighbours.
MASK_MIN_RUN = 12


@dataclass
class CurveSpec:
    """One diffusion curve ready for :meth:`HierarchicalPVG.add_curve`.

    Attributes
    ----------
    points : (N, 2) float64
        Vertices ``(x, y)``; closed curves repeat the first vertex last.
    left, right : (N, 3) float64
        RGB in [0, 1] on the left (``(dy, −dx)``) and right side per vertex.
    label : str
        Semantic part (:data:`pvgcl.model.CURVE_LABELS`).
    in_mask : bool
        Whether the curve lies in the DC mask ``I_m``.
    strength : float
        Mean edge strength along the curve (for ranking; not stored in the PVG).
    side_labels : (str, str) or (None, None)
        The part on the left and on the right side.
    """

    points: np.ndarray
    left: np.ndarray
    right: np.ndarray
    label: str = "skin"
    in_mask: bool = True
    strength: float = 0.0
    side_labels: tuple = (None, None)

    @property
    def closed(self) -> bool:
        return len(self.points) > 2 and bool(np.all(self.points[0] == self.points[-1]))

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.points, axis=0).T).sum())


def _runs(flags: np.ndarray, min_run: int, closed: bool):
    """Split a boolean sequence into runs, merging runs shorter than ``min_run``."""
    n = len(flags)
    f = flags.copy()
    for _ in range(3):  # merging can create new short runs; a few passes settle it
        change = np.nonzero(f[1:] != f[:-1])[0] + 1
        bounds = np.concatenate([[0], change, [n]])
        lengths = np.diff(bounds)
        short = np.nonzero(lengths < min_run)[0]
        if len(short) == 0 or len(lengths) == 1:
            break
        for r in short:
            a, b = bounds[r], bounds[r + 1]
            f[a:b] = ~f[a]
    change = np.nonzero(f[1:] != f[:-1])[0] + 1
    bounds = np.concatenate([[0], change, [n]])
    runs = [(int(bounds[i]), int(bounds[i + 1]), bool(f[bounds[i]])) for i in range(len(bounds) - 1)]
    if closed and len(runs) > 1 and runs[0][2] == runs[-1][2]:
        # the loop's first and last runs are one run across the seam
        a0, b0, v = runs.pop(0)
        a1, b1, _ = runs.pop()
        runs.append((a1, b0 + n, v))
    return runs


def extract_curves(image_rh, edges, dc_mask, labels, *, min_length=None,
                   length_budget=LENGTH_BUDGET, tolerance=GEOMETRY_TOLERANCE,
                   color_tolerance=COLOR_TOLERANCE):
    """Diffusion curves of a portrait from its probability edges and DC mask.

    Parameters
    ----------
    image_rh : (H, W, 3) float array
        ``I_rh``, RGB in [0, 1]: the boundary colours come from it.
    edges : EdgeMap
        :func:`~.edges.probability_edges` of ``image_rh``.
    dc_mask : (H, W) float array or None
        ``I_m`` (:func:`~.dcmask.dc_mask`); None marks every curve in-mask.
    labels : (H, W) int array or None
        CelebAMask-HQ label ids (e.g. :func:`pvgcl.vectorization.parsing.parse_face`); None
        labels every curve ``"skin"``.
    min_length : float, optional
        Shortest kept curve, pixels (default :func:`default_min_length`).
    length_budget : float
        Largest total curve length as a fraction of the pixel count; the
        weakest curves go first when the edges exceed it.
    tolerance, color_tolerance : float
        Simplification tolerances (:func:`simplify`).

    Returns
    -------
    list of CurveSpec
        Strongest first.
    """
    img, near_mask, lab = _checked_inputs(image_rh, edges, dc_mask, labels)
    h, w = img.shape[:2]
    if min_length is None:
        min_length = default_min_length((h, w))
    face = face_saliency(lab, min_length) if lab is not None else None
    pieces = _pieces(edges, near_mask, min_length, face)
    labelled = (curve_labels(lab, [(p.dense, p.closed) for p in pieces]) if lab is not None
                else [CurveLabels("skin", (None, None))] * len(pieces))
    kept = select(pieces, labelled, length_budget * h * w, min_length, face)
    return _specs(img, [pieces[i] for i in kept], [labelled[i] for i in kept],
                  tolerance, color_tolerance)


def _checked_inputs(image_rh, edges, dc_mask, labels):
    """``(image, near_mask, labels)``: the image as C-contiguous float32, the
    pixels within MASK_REACH of the DC mask (None without one) and the label
    map (or None), all checked against the image's size."""
    img = np.asarray(image_rh)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image_rh must be H×W×3, got shape {img.shape}")
    img = np.ascontiguousarray(img, dtype=np.float32)
    h, w = img.shape[:2]
    if edges.thin.shape != (h, w):
        raise InputError(f"edge map is {edges.thin.shape}, image_rh is {(h, w)}")
    near_mask = None
    if dc_mask is not None:
        m = np.asarray(dc_mask, np.float32)
        if m.shape != (h, w):
            raise InputError(f"dc_mask is {m.shape}, image_rh is {(h, w)}")
        k = 2 * MASK_REACH + 1
        near_mask = cv2.dilate((m > MASK_LEVEL).astype(np.uint8),
                               cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) > 0
    lab = None
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (h, w):
            raise InputError(f"labels are {lab.shape}, image_rh is {(h, w)}")
    return img, near_mask, lab


def _pieces(edges, near_mask, min_length, face) -> list:
    """The traced chains of at least their minimum length (chains that touch
    the face may be as short as its features), split into runs of one
    DC-mask membership (each piece's length computed once)."""
    strength = np.asarray(edges.strength, np.float32)
    face_min = face.min_length if face is not None else min_length
    pieces = []
    chains = trace_chains(edges.thin)
    # most chains are specks: ruled out by their batched lengths
    for (rc, closed), rough in zip(chains, chain_lengths(chains)):
        if rough < face_min - LENGTH_MARGIN:
            continue
        xy = rc[:, ::-1].astype(np.float64)
        length = chain_length(xy, closed)
        if length < face_min:
            continue
        local_min = min_length
        if face is not None and face_min < min_length and face.near[rc[:, 0], rc[:, 1]].any():
            local_min = face_min
        if length < local_min:
            continue
        flags = (near_mask[rc[:, 0], rc[:, 1]] if near_mask is not None
                 else np.ones(len(rc), bool))
        s = strength[rc[:, 0], rc[:, 1]]
        runs = ([(0, len(flags), bool(flags[0]))] if flags.all() or not flags.any()
                else _runs(flags, MASK_MIN_RUN, closed))
        if len(runs) == 1:
            pieces.append(Piece(xy, closed, runs[0][2], float(s.mean()), length, local_min))
            continue
        n = len(xy)
        for a, b, inside in runs:
            idx = np.arange(a, b + 1) % n if closed else np.arange(a, min(b + 1, n))
            part = xy[idx]
            part_length = chain_length(part)
            if part_length >= local_min:
                pieces.append(Piece(part, False, inside, float(s[idx].mean()), part_length,
                                    local_min))
    return pieces


def _specs(img, kept, labelled, tolerance, color_tolerance) -> list:
    """The kept pieces as curves: side colours, then geometry and colours
    simplified together (batched over all curves)."""
    grad = gradient_magnitude(img)
    grad_scale = float(np.median(grad[::4, ::4]))
    dense = [(p.dense, p.closed) for p in kept]
    colours = side_colors_many(img, grad, dense, side_reach(img.shape), grad_scale)
    keeps = simplify_many([(d, np.hstack(c)) for (d, _), c in zip(dense, colours)],
                          tolerance, color_tolerance)
    return [CurveSpec(d[keep], left[keep], right[keep], lab.label, bool(p.in_mask), p.strength,
                      lab.sides)
            for (d, _), (left, right), keep, lab, p in zip(dense, colours, keeps, labelled, kept)]


def trace_curves(thin_mask, min_length=None, tolerance=GEOMETRY_TOLERANCE):
    """Polylines of a thin edge mask: trace, drop short pieces, simplify.

    Parameters
    ----------
    thin_mask : (H, W) bool array_like
        Edge pixels (e.g. :attr:`EdgeMap.thin`); thinned here again.
    min_length : float, optional
        Shortest kept polyline in pixels; default :func:`default_min_length`.
    tolerance : float
        Douglas–Peucker tolerance in pixels.

    Returns
    -------
    list of (N, 2) float64 ndarray
        Vertices ``(x, y)``; a closed loop repeats its first vertex last.
    """
    mask = np.asarray(thin_mask)
    if mask.ndim != 2:
        raise InputError(f"thin_mask must be a 2-D array, got shape {mask.shape}")
    if min_length is None:
        min_length = default_min_length(mask.shape)
    out = []
    for rc, closed in trace_chains(mask):
        xy = rc[:, ::-1].astype(np.float64)
        if closed:
            xy = np.vstack([xy, xy[:1]])
        if chain_length(xy) < min_length:
            continue
        out.append(xy[simplify(xy, tolerance=tolerance)])
    return out


def anchor_curve(image_rh) -> CurveSpec:
    """A curve along the top row, for images in which no edge qualifies.

    A PVG needs Dirichlet pixels (without any, Δu = f fixes u only up to a
    constant).  Its left side falls outside the image; its right side, one
    row down, takes the row's colours at the two ends (the top-level
    fields' offsets make the render exact there).
    """
    img = np.asarray(image_rh, dtype=np.float64)
    h, w = img.shape[:2]
    row = min(1, h - 1)
    points = np.array([[0.0, 0.0], [w - 1.0, 0.0]])
    right = np.clip(img[row, [0, w - 1]], 0, 1)
    return CurveSpec(points, right.copy(), right, "background", False, 0.0,
                     ("background", "background"))


#: Curve colours are rounded to this many decimals (5e-5, 0.013/255: invisible, and
#: base + top does not depend on them); it keeps the ``.pvg`` manifest short.
COLOUR_DECIMALS = 4


def _rounded_colours(colours: list) -> list:
    """Each curve's colours clipped to [0, 1] and rounded to COLOUR_DECIMALS.

    Per-vertex colours (N×3) of one dtype go through in one pass over all
    curves (elementwise: the same values as curve by curve, in a fraction of
    the calls); anything else curve by curve."""
    if not all(np.ndim(c) == 2 for c in colours) or len({np.asarray(c).dtype for c in colours}) > 1:
        return [np.round(np.clip(c, 0, 1), COLOUR_DECIMALS) for c in colours]
    ends = np.cumsum([len(c) for c in colours])[:-1]
    return np.split(np.round(np.clip(np.concatenate(colours), 0, 1), COLOUR_DECIMALS), ends)


def add_curves(pvg, specs):
    """Add :class:`CurveSpec` curves to a PVG's base level; returns the new curves."""
    if not specs:
        return []
    lefts, rights = (_rounded_colours([getattr(spec, side) for spec in specs])
                     for side in ("left", "right"))
    return [pvg.add_curve(spec.points, left, right, label=spec.label, in_mask=spec.in_mask,
                          side_labels=spec.side_labels)
            for spec, left, right in zip(specs, lefts, rights)]
