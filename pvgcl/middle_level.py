"""The middle level: regions' Laplacian patterns and their composition into ``f``.

Rendered in list order (first is lowest), each region on its support with its
pattern ``p`` and opacity α (see :mod:`pvgcl.rasterize` for the whole
composition):

- a soft light (:mod:`pvgcl.light`): ``p = Δ₅ g`` of its light image ``g``,
  and ``α·g`` on the curve pixels (``offsets`` of :func:`apply_middle`), so
  the render changes by exactly ``α·g``;
- a mesa (the paper's): ``p = −P/|Ω′|`` on Ω′ and ``+P/|Ω∖Ω′|`` on the ring.

``"dodge"`` (paper Eq. 4) and ``"burn"`` (Eq. 5) add ``α·p``; ``"alpha"``
(Eq. 3) sets ``f ← (1 − α)·f + α·p`` on the support, curve pixels unchanged.
With the residual field rendered, each extracted region's origin is
subtracted first (times the residual's coefficient): the residual already
holds the photo's light, so an unedited PVG renders the photo and an edit
changes it by exactly the difference it makes.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .levels import REGION_KIND_OF
from .light import laplacian5, query_profile, soft_profile
from .render_grid import POLY_SHIFT, to_render_coords

#: Where a 5-point Laplacian of a function can be non-zero: its support grown by this.
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


@dataclass
class RegionPattern:
    """A region's Laplacian pattern on its bounding box (render coordinates).

    ``support`` is where the pattern may be non-zero (a mesa's Ω), ``pattern``
    the region's part of ``f`` (a mesa: ``−P/|Ω′|`` on Ω′ and ``+P/|Ω∖Ω′|``
    on the ring; a soft light: ``Δ₅ g``), ``light`` a soft light's image
    ``g`` (None for a mesa), which it also adds on the curve pixels; all
    cover rows ``y0:y0+h`` and columns ``x0:x0+w``.
    """

    y0: int
    x0: int
    support: np.ndarray
    pattern: np.ndarray
    light: np.ndarray = None

    @property
    def window(self):
        h, w = self.support.shape
        return slice(self.y0, self.y0 + h), slice(self.x0, self.x0 + w)


def region_pattern(polygon, holes, laplacian, delta, shape, scale: float = 1.0):
    """Rasterize one region's Laplacian pattern (see :class:`RegionPattern`).

    Parameters
    ----------
    polygon : (N, 2) array, PVG pixel coordinates
    holes : sequence of (M, 2) arrays
    laplacian : (3,) array
        Integral Laplacian P; it is invariant under scaling (a sum over pixels
        of ``f`` approximates ``∫Δu dA``, which has no length unit).
    delta : float
        Shrink distance in PVG pixels (scaled with the render).
    shape : (H, W) of the render
    Returns ``None`` when the region covers no pixel of the render.
    """
    h, w = shape
    outer = to_render_coords(polygon, scale)
    lo = np.floor(outer.min(axis=0)).astype(int) - 1
    hi = np.ceil(outer.max(axis=0)).astype(int) + 2
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], w), min(hi[1], h)
    if x1 <= x0 or y1 <= y0:
        return None
    # One pixel of padding beyond the window so the distance transform sees
    # the outside of regions cut by the image border as outside.
    canvas = np.zeros((y1 - y0 + 2, x1 - x0 + 2), dtype=np.uint8)
    origin = np.array([x0 - 1, y0 - 1], dtype=np.float64)

    def fixed(poly):
        return np.rint((poly - origin) * (1 << POLY_SHIFT)).astype(np.int32)

    cv2.fillPoly(canvas, [fixed(outer)], 1, lineType=cv2.LINE_8, shift=POLY_SHIFT)
    for hole in holes:
        cv2.fillPoly(canvas, [fixed(to_render_coords(hole, scale))], 0,
                     lineType=cv2.LINE_8, shift=POLY_SHIFT)
    support = canvas[1:-1, 1:-1].astype(bool)
    if not support.any():
        return None
    # Distance of each pixel of Ω to the nearest pixel outside Ω (border
    # pixels of Ω are at distance 1).  Regions touching the image border are
    # not shrunk from the border itself, so pad the window with Ω there.
    dist_canvas = canvas            # distanceTransform does not write its input
    if x0 == 0 or y0 == 0 or x1 == w or y1 == h:
        dist_canvas = canvas.copy()
        if x0 == 0:
            dist_canvas[:, 0] = dist_canvas[:, 1]
        if y0 == 0:
            dist_canvas[0, :] = dist_canvas[1, :]
        if x1 == w:
            dist_canvas[:, -1] = dist_canvas[:, -2]
        if y1 == h:
            dist_canvas[-1, :] = dist_canvas[-2, :]
    dist = cv2.distanceTransform(dist_canvas, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    inner = support & (dist > delta * scale)
    if not inner.any():
        inner = support & (dist >= dist[support].max())
    return RegionPattern(int(y0), int(x0), support, _ring_pattern(support, inner, laplacian))


def _ring_pattern(support, inner, laplacian):
    """``−P/|Ω′|`` on Ω′ (``inner`` ⊆ ``support``), ``+P/|Ω∖Ω′|`` on the ring,
    zero elsewhere: (h, w, 3) float32, all zero when the ring is empty."""
    shape = support.shape + (3,)
    n_inner = np.count_nonzero(inner)
    n_ring = np.count_nonzero(support) - n_inner
    if n_ring == 0:
        return np.zeros(shape, dtype=np.float32)
    p = np.asarray(laplacian, dtype=np.float64)
    # Each pixel's label (0 outside Ω, 1 on Ω′, 2 on the ring) looked up in a
    # table per channel: 10× faster than numpy's boolean assignment of a
    # 3-vector, and 1.7× faster than one three-channel look-up.
    table = np.zeros((3, 256), dtype=np.float32)
    table[:, 1] = (-p / n_inner).astype(np.float32)
    table[:, 2] = (p / n_ring).astype(np.float32)
    labels = support.view(np.uint8) * 2 - inner.view(np.uint8)
    return cv2.merge([cv2.LUT(labels, table[ch]) for ch in range(3)]).reshape(shape)


def soft_pattern(polygon, holes, amplitude, feather, shape, scale: float = 1.0):
    """A soft light's :class:`RegionPattern` (see :mod:`pvgcl.light`): its
    image ``g = amplitude · m̂`` and ``Δ₅ g`` (renderer convention, Neumann at
    the image border) on its window; None when it covers no pixel."""
    prof = soft_profile(polygon, holes, feather, scale, shape)
    if prof is None:
        return None
    y0, x0, m = prof
    g = m[..., None] * np.asarray(amplitude, dtype=np.float32)
    support = cv2.dilate((m > 0).view(np.uint8), _CROSS).view(bool)
    return RegionPattern(y0, x0, support, laplacian5(g), g)


def light_share_at(region, x: float, y: float) -> float:
    """How much of its peak a region's light has at ``(x, y)``: ``m̂`` there
    for a soft light (0 outside its support), 1 or 0 (in Ω or not) for a mesa."""
    if region.profile == "mesa":
        return float(region.contains(x, y))
    prof = query_profile(region.polygon, region.holes, region.feather)
    if prof is None:
        return 0.0
    y0, x0, m, s = prof
    row, col = int(round((y + 0.5) * s - 0.5)) - y0, int(round((x + 0.5) * s - 0.5)) - x0
    if 0 <= row < m.shape[0] and 0 <= col < m.shape[1]:
        return float(m[row, col])
    return 0.0


def _pattern_of(region, shape, scale, origin=False, cache=None, used=None):
    """The region's (or its origin's) :class:`RegionPattern`; with ``cache`` (a
    dict) looked up by a snapshot of everything the pattern depends on
    (:meth:`~pvgcl.model.Region.state`, render shape and scale — not opacity
    or blend), the key added to the set ``used``."""
    state = region.origin_state() if origin else region.state()
    if cache is None:
        return state_pattern(state, shape, scale)
    profile, polygon, holes, strength, width = state
    key = (profile, _array_key(polygon), tuple(_array_key(h) for h in holes),
           _array_key(strength), float(width), tuple(shape), float(scale))
    pat = cache.get(key, False)
    if pat is False:
        pat = cache[key] = state_pattern(state, shape, scale)
        if pat is not None:   # shared between calls: read-only
            for a in (pat.support, pat.pattern, pat.light):
                if a is not None:
                    a.flags.writeable = False
    used.add(key)
    return pat


def state_pattern(state, shape, scale: float = 1.0):
    """The :class:`RegionPattern` of a region state (:meth:`~pvgcl.model.Region.state`)."""
    profile, polygon, holes, strength, width = state
    if profile == "mesa":
        return region_pattern(polygon, holes, strength, width, shape, scale)
    return soft_pattern(polygon, holes, strength, width, shape, scale)


def _array_key(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.shape, a.tobytes()


def apply_middle(f: np.ndarray, pvg, kinds, scale: float = 1.0, cache=None,
                 log=None, offsets=None) -> np.ndarray:
    """Apply the rendered middle-level regions onto a top-level Laplacian.

    ``f`` (H×W×3 float32) is modified in place and returned; see the module
    docstring for the composition rules.  ``cache``: optional dict of region
    patterns kept between calls (the :class:`~pvgcl.renderer.Renderer` keeps
    one per system); after the call it holds only the patterns this call used.
    The result does not depend on it.  ``log``: optional list that receives,
    per step, ``((y0, y1, x0, x1), key)``: the box the step changes and what
    decides its effect there (the same key and the same steps before it, the
    same result; see :func:`changed_box_between`).  ``offsets``: optional
    H×W×3 float32 array that receives, in place, the soft lights' images
    ``g`` (weighted like their patterns, the origins' subtracted), which
    belong on the curve pixels (:func:`rasterize` adds them there); without
    it they are left out.
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    used = set()
    if cache is None:
        # Still share patterns within the call: an unedited region's origin
        # is its current state, so compensation and region use one pattern.
        return _apply_middle(f, pvg, kinds, scale, {}, used, log, offsets)
    try:
        return _apply_middle(f, pvg, kinds, scale, cache, used, log, offsets)
    finally:
        for key in [k for k in cache if k not in used]:
            del cache[key]


def changed_box_between(old_log, new_log):
    """The box ``(y0, y1, x0, x1)`` outside which two :func:`apply_middle`
    runs (their ``log``) onto the same top level give the same ``f``, or
    None where they give the same ``f``.

    Every step changes ``f`` only inside its box, and the steps up to the
    first that differs give the same ``f``.  From there on, additive steps
    commute, so the steps that differ (as multisets) bound the difference;
    if an alpha blend follows, every later step's box counts."""
    old = [entry[:2] for entry in old_log]
    new = [entry[:2] for entry in new_log]
    first = next((i for i, (a, b) in enumerate(zip(old, new)) if a != b), min(len(old), len(new)))
    old, new = old[first:], new[first:]
    if not old and not new:
        return None
    if any(key[2] == "alpha" for _, key in old + new):
        boxes = [box for box, _ in old + new]
    else:
        from collections import Counter
        boxes = [box for box, _ in (Counter(old) - Counter(new)) + (Counter(new) - Counter(old))]
        if not boxes:
            return None
    y0, x0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
    y1, x1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
    return y0, y1, x0, x1


def rendered_regions(pvg, kinds) -> list:
    """The regions of ``pvg`` that ``kinds`` (a frozenset from
    :func:`parse_levels`) renders, in list order; none means
    :func:`apply_middle` leaves ``f`` as it is."""
    return [r for r in pvg.regions if REGION_KIND_OF[r.kind] in kinds]


def _apply_middle(f, pvg, kinds, scale, cache, used, log=None, offsets=None):
    regions = rendered_regions(pvg, kinds)
    if not regions:
        return f
    shape = f.shape[:2]
    weight = _compensation_weight(pvg, kinds)
    if weight:
        for region in regions:
            if region.origin is None:
                continue
            pat = _pattern_of(region, shape, scale, origin=True, cache=cache, used=used)
            if pat is not None:
                a = weight * region.origin["opacity"]
                _add_into(f[pat.window], a * pat.pattern, subtract=True)
                if offsets is not None and pat.light is not None:
                    _add_into(offsets[pat.window], a * pat.light, subtract=True)
                _log_step(log, pat, a, "subtract")
    for region in regions:
        pat = _pattern_of(region, shape, scale, cache=cache, used=used)
        if pat is None:
            continue
        a = region.opacity
        window = f[pat.window]
        if region.blend == "alpha":
            s = pat.support
            window[s] = (1.0 - a) * window[s] + a * pat.pattern[s]
        else:
            _add_into(window, a * pat.pattern)
            if offsets is not None and pat.light is not None:
                _add_into(offsets[pat.window], a * pat.light)
        _log_step(log, pat, a, "alpha" if region.blend == "alpha" else "add")
    return f


def has_lights(pvg, kinds) -> bool:
    """Whether a rendered region is a soft light (whose image ``g`` also
    goes on the curve pixels; see :func:`apply_middle`)."""
    return any(r.profile == "soft" for r in rendered_regions(pvg, kinds))


def _log_step(log, pat, weight, mode):
    """One step of :func:`apply_middle`'s ``log``: its box, its key (the
    pattern by identity: cached patterns are shared, a changed region gets a
    new one), and the pattern itself, which keeps that identity unique while
    the log lives."""
    if log is not None:
        rows, cols = pat.window
        log.append(((rows.start, rows.stop, cols.start, cols.stop),
                    (id(pat), float(weight), mode), pat))


def _add_into(window: np.ndarray, term: np.ndarray, subtract: bool = False):
    """``window += term`` (``-=`` with ``subtract``) in place.

    For float32 through OpenCV, which adds into the strided window of ``f``
    several times faster than numpy, with the same IEEE float32 sums."""
    if window.dtype != np.float32 or term.dtype != np.float32:
        if subtract:
            window -= term
        else:
            window += term
        return
    out = (cv2.subtract if subtract else cv2.add)(window, term, dst=window)
    if out is not window:                   # OpenCV could not write in place
        window[...] = out


def _compensation_weight(pvg, kinds) -> float:
    residual = pvg.fields.get("residual")
    if "rpr" not in kinds or residual is None or not residual.enabled:
        return 0.0
    return residual.coefficient
