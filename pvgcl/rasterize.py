"""Rasterization: from primitives to the discrete Poisson system.

:func:`rasterize` turns a :class:`~pvgcl.model.HierarchicalPVG` into the system
the renderer solves, per channel::

    u[y,x-1] + u[y,x+1] + u[y-1,x] + u[y+1,x] - deg·u[y,x] = f[y,x]   off the mask
    u[y,x] = values[y,x]                                             on the mask

with a Neumann image border (an outside neighbour is dropped and ``deg``
counts the inside neighbours only).

How the levels compose into ``f`` (the "laplacian" of the system)
-----------------------------------------------------------------
1. **top**: ``f = Σ coefficient·field`` over the enabled fields whose kind is
   rendered (``"fpr"`` → ``"fine"``, ``"rpr"`` → ``"residual"``).
2. **compensation**: when the residual field is rendered together with middle
   regions, each rendered region's *extracted* state (``region.origin``) is
   subtracted, scaled by the residual's coefficient: the residual field of a
   vectorized portrait already holds its highlights and shadows, so an
   unedited PVG renders the photo with or without the middle level, and only
   edits of the regions (strength, opacity, shape, removal) change it.
3. **middle**: regions are applied in list order (first is lowest), each on
   its support Ω with its pattern ``p`` (``−P/|Ω′|`` on Ω′, ``+P/|Ω∖Ω′|`` on
   the ring) and opacity α:

   - ``"dodge"`` (paper Eq. 4) and ``"burn"`` (Eq. 5): ``f ← f + α·p``.  The
     two are the same operation in the Laplacian domain (``Δ1 = 0``); the mode
     records the intent (dodge brightens with ``P > 0``, burn darkens with
     ``P < 0``).
   - ``"alpha"`` (Eq. 3): ``f ← (1 − α)·f + α·p`` on Ω; outside Ω unchanged.

The base level gives the mask and its values; ``f`` is zero on the mask.
The rendered top-level fields also add ``Σ coefficient·field.boundary`` to the
values on the mask (see :class:`~pvgcl.model.Field`): with both fields an
unedited vectorized portrait renders the photo on the curve pixels too.

Curves are rasterized per side (:mod:`pvgcl.base_level`, re-exported
here); the render grid is :mod:`pvgcl.render_grid`'s.
"""
from __future__ import annotations

import itertools
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np

from .base_level import (LEFT_SIDE, RIGHT_SIDE, SAMPLE_STEP, SIDE_OFFSET,  # noqa: F401
                           rasterize_base, side_normals)
from .levels import (FIELD_KIND_OF, LEVEL_KINDS, PRIMITIVE_KINDS, REGION_KIND_OF,  # noqa: F401
                     parse_levels)
from .errors import InputError
from .model import HierarchicalPVG, default_delta
from .render_grid import (MAX_RENDER_COORDINATE, POLY_SHIFT, scaled_shape,  # noqa: F401
                          to_render_coords)
from .top_level import top_boundary, top_laplacian


@dataclass
class DiscreteSystem:
    """The discrete Poisson problem of a PVG.

    Attributes
    ----------
    mask : (H, W) bool
        Dirichlet (diffusion-curve) pixels.
    values : (H, W, 3) float32
        Colours on the mask (zero elsewhere).
    laplacian : (H, W, 3) float32
        The right-hand side ``f`` (zero on the mask).
    """

    mask: np.ndarray
    values: np.ndarray
    laplacian: np.ndarray

    @property
    def shape(self):
        return self.mask.shape

    @property
    def dirichlet_ratio(self) -> float:
        """Fraction of pixels on the mask."""
        return float(self.mask.mean())


@dataclass
class RegionPattern:
    """A region's Laplacian pattern on its bounding box (render coordinates).

    ``support`` is Ω, ``pattern`` is ``−P/|Ω′|`` on Ω′ and ``+P/|Ω∖Ω′|`` on the
    ring, zero outside Ω; both cover rows ``y0:y0+h`` and columns ``x0:x0+w``.
    """

    y0: int
    x0: int
    support: np.ndarray
    pattern: np.ndarray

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


def _pattern_of(region, shape, scale, origin=False, cache=None, used=None):
    """The region's (or its origin's) :class:`RegionPattern`; with ``cache`` (a
    dict) looked up by a snapshot of everything the pattern depends on
    (geometry, P, δ, render shape and scale — not opacity or blend), the key
    added to the set ``used``."""
    if origin:
        o = region.origin
        delta = o["delta"] if o["delta"] is not None else default_delta(o["polygon"])
        args = (o["polygon"], o["holes"], o["laplacian"], delta)
    else:
        args = (region.polygon, region.holes, region.laplacian, region.delta)
    if cache is None:
        return region_pattern(*args, shape, scale)
    polygon, holes, laplacian, delta = args
    key = (_array_key(polygon), tuple(_array_key(h) for h in holes), _array_key(laplacian),
           float(delta), tuple(shape), float(scale))
    pat = cache.get(key, False)
    if pat is False:
        pat = cache[key] = region_pattern(*args, shape, scale)
        if pat is not None:   # shared between calls: read-only
            pat.support.flags.writeable = pat.pattern.flags.writeable = False
    used.add(key)
    return pat


def _array_key(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.shape, a.tobytes()


def apply_middle(f: np.ndarray, pvg, kinds, scale: float = 1.0, cache=None,
                 log=None) -> np.ndarray:
    """Apply the rendered middle-level regions onto a top-level Laplacian.

    ``f`` (H×W×3 float32) is modified in place and returned; see the module
    docstring for the composition rules.  ``cache``: optional dict of region
    patterns kept between calls (the :class:`~pvgcl.renderer.Renderer` keeps
    one per system); after the call it holds only the patterns this call used.
    The result does not depend on it.  ``log``: optional list that receives,
    per step, ``((y0, y1, x0, x1), key)``: the box the step changes and what
    decides its effect there (the same key and the same steps before it, the
    same result; see :func:`changed_box_between`).
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    used = set()
    if cache is None:
        # Still share patterns within the call: an unedited region's origin
        # is its current state, so compensation and region use one pattern.
        return _apply_middle(f, pvg, kinds, scale, {}, used, log)
    try:
        return _apply_middle(f, pvg, kinds, scale, cache, used, log)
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


def _apply_middle(f, pvg, kinds, scale, cache, used, log=None):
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
        _log_step(log, pat, a, "alpha" if region.blend == "alpha" else "add")
    return f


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


def rasterize(pvg, levels=None, scale: float = 1.0) -> DiscreteSystem:
    """The discrete Poisson system of ``pvg`` for the chosen levels.

    Parameters
    ----------
    pvg : HierarchicalPVG
    levels : see :func:`parse_levels`; default all levels.
    scale : float
        Render size relative to the PVG grid (2.0 doubles width and height).

    Returns
    -------
    DiscreteSystem
        ``mask`` (H×W bool), ``values`` and ``laplacian`` (H×W×3 float32) of
        the render grid ``(round(height·scale), round(width·scale))``.
    """
    if not isinstance(pvg, HierarchicalPVG):
        raise InputError(f"rasterize() needs a HierarchicalPVG, got {type(pvg).__name__}")
    return SystemBuilder(pvg, levels, scale).update().system()


#: Versions of built right-hand sides: unique across builders.
_VERSIONS = itertools.count(1)


@dataclass
class BaseState:
    """The base level of one render scale, shared by its builders."""

    version: int = -1           # the PVG's base version it holds
    mask: np.ndarray = None     # (H, W) bool Dirichlet pixels
    values: np.ndarray = None   # (H, W, 3) float32 curve colours on them
    index: np.ndarray = None    # int32 row-major indices of the mask's pixels


@dataclass
class SystemUpdate:
    """The current system of a :class:`SystemBuilder` and what changed.

    Attributes
    ----------
    mask, index : the Dirichlet mask and its pixels' row-major indices
    mask_version : int
        The PVG's base version the mask is of.
    values : (n, 3) float32
        The mask pixels' values (curve colours plus the rendered fields'
        offsets), in ``index`` order.
    values_version : ValuesVersion
        What ``values`` are of (equal versions, equal values).
    f : (H·W·3,) float32
        The right-hand side, interleaved (not zeroed on the mask: the solver
        ignores it there).
    f_version : int
        Changes whenever ``f`` is rebuilt.
    f_box, f_box_since : tuple or None, int or None
        The box ``(y0, y1, x0, x1)`` outside which ``f`` equals the ``f`` of
        version ``f_box_since`` (None: unknown, or no previous ``f``).
    rasterized : list of str
        Levels rebuilt by this update, among "top", "middle", "base".
    times : dict
        Seconds spent on "base", "top" and "middle".
    """

    mask: np.ndarray
    index: np.ndarray
    mask_version: int
    values: np.ndarray
    values_version: object
    f: np.ndarray
    f_version: int
    f_box: tuple = None
    f_box_since: int = None
    rasterized: list = field(default_factory=list)
    times: dict = field(default_factory=dict)

    def system(self) -> DiscreteSystem:
        """The update as a :class:`DiscreteSystem` (new arrays)."""
        h, w = self.mask.shape
        values = np.zeros((h, w, 3), np.float32)
        values.reshape(-1, 3)[self.index] = self.values
        f = self.f.reshape(h, w, 3).copy()
        zero_on_mask(f, self.mask)
        return DiscreteSystem(self.mask.copy(), values, f)


class SystemBuilder:
    """The system of ``pvg`` for ``levels`` at ``scale``, rebuilt incrementally.

    :meth:`update` re-rasterizes only the levels whose change counter moved
    (``pvg.version("base" | "middle" | "top")``): the base level (in a worker
    thread, while this one does the others), the top level's Laplacian and
    curve-pixel offsets, and the middle level's regions, which are applied
    onto a copy of the top level with each region's pattern cached by its
    geometry and P (an edit re-rasterizes only the regions it changed).

    Parameters
    ----------
    pvg : HierarchicalPVG
    levels : see :func:`parse_levels`
    scale : float
    base : BaseState, optional
        The base level of this scale, shared with the other builders of it.
    """

    def __init__(self, pvg, levels=None, scale: float = 1.0, base: BaseState = None):
        self.pvg = pvg
        self.kinds = parse_levels(levels) if not isinstance(levels, frozenset) else levels
        self.scale = float(scale)
        self.shape = scaled_shape(pvg, self.scale)
        self.base = BaseState() if base is None else base
        self._top = None            # TopState of the cached top level
        self._f = None              # FState of the built f
        self._values = None         # ValuesState of the built values
        self._f_host = None         # buffer f is built in (a fresh one costs its page faults)
        self._patterns = {}         # region pattern cache (apply_middle)

    def update(self) -> SystemUpdate:
        """Rebuild what changed since the last update; the current system."""
        pvg = self.pvg
        vb, vt, vm = pvg.version("base"), pvg.version("top"), pvg.version("middle")
        times = dict.fromkeys(("base", "top", "middle"), 0.0)
        rasterized = []
        job = (_BASE_WORKER.submit(_timed, _rasterize_base, pvg, self.scale, vb)
               if self.base.version != vb else None)
        # off the PVG's own grid the offsets are made for the render's curve pixels
        top_for = vt if self.shape == pvg.shape else (vt, vb)
        if self._top is None or self._top.made_for != top_for:
            t = time.perf_counter()
            self._top = _TopState(top_for, top_laplacian(pvg, self.kinds, self.scale),
                                  top_boundary(pvg, self.kinds, self.scale))
            times["top"] = time.perf_counter() - t
            rasterized.append("top")
        box = since = None
        if self._f is None or self._f.made_for != (vt, vm):
            t = time.perf_counter()
            box, since = self._build_f(vt, vm)
            times["middle"] = time.perf_counter() - t
            rasterized.append("middle")
        if job is not None:
            state, times["base"] = job.result()
            self.base.version, self.base.mask, self.base.values, self.base.index = state
            rasterized.append("base")
        values_for = ValuesVersion(self.base.version, None if self._top.offsets is None
                                   else (top_for, self.kinds))
        if self._values is None or self._values.version != values_for:
            self._values = _ValuesState(values_for, self._mask_values())
        base = self.base
        return SystemUpdate(base.mask, base.index, base.version, self._values.values,
                            self._values.version, self._f.f, self._f.version, box, since,
                            rasterized, times)

    def _build_f(self, vt, vm):
        """Build f; returns the box where it differs from the previous f and
        that f's version (both None when unknown)."""
        pvg, top_f = self.pvg, self._top.laplacian
        steps = []
        if rendered_regions(pvg, self.kinds):
            # apply_middle writes into f: the cached top level stays intact
            if self._f_host is None or self._f_host.shape != top_f.shape:
                self._f_host = np.empty_like(top_f)
            np.copyto(self._f_host, top_f)
            f = apply_middle(self._f_host, pvg, self.kinds, self.scale, cache=self._patterns,
                             log=steps)
        else:
            f = top_f                       # nothing to apply: f is the top level
            self._patterns.clear()          # (as apply_middle prunes unused patterns)
        old = self._f
        box = since = None
        if old is not None and old.made_for[0] == vt:
            # With the same top level, the regions that changed bound where f did.
            box, since = changed_box_between(old.steps, steps), old.version
        # f is float32 and contiguous: a view, no copy
        flat = np.ascontiguousarray(f, dtype=np.float32).ravel()
        self._f = _FState((vt, vm), flat, steps, next(_VERSIONS))
        return box, since

    def _mask_values(self) -> np.ndarray:
        """The mask pixels' values: curve colours plus the top level's offsets."""
        index = self.base.index
        values = self.base.values.reshape(-1, 3)[index]
        if self._top.offsets is not None:
            values += self._top.offsets.reshape(-1, 3)[index]
        return values


@dataclass
class _TopState:
    made_for: object        # the top version (and base version off the PVG's grid)
    laplacian: np.ndarray   # (H, W, 3) float32
    offsets: np.ndarray     # (H, W, 3) float32 or None


@dataclass
class _FState:
    made_for: tuple         # (top version, middle version)
    f: np.ndarray           # flat float32
    steps: list             # apply_middle's log of the steps that built f
    version: int


@dataclass(frozen=True)
class ValuesVersion:
    """What Dirichlet values are of: the base version and, when the top
    level adds offsets, the top level's version and the rendered kinds."""

    base: int
    offsets: object = None


@dataclass
class _ValuesState:
    version: ValuesVersion
    values: np.ndarray      # (n, 3) float32


#: One worker: rasterizes the base level while the caller does the others.
_BASE_WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pvgcl-base")


def _rasterize_base(pvg, scale, version):
    """``(version, mask, values, index)`` of the base level at ``scale``."""
    mask, values = rasterize_base(pvg, scale)
    return version, mask, values, np.flatnonzero(mask).astype(np.int32)


def _timed(fn, *args):
    """``(fn(*args), seconds it took)``."""
    t = time.perf_counter()
    return fn(*args), time.perf_counter() - t


# Through OpenCV's per-pixel masks: numpy's boolean indexing of (H, W, 3)
# arrays by an (H, W) mask gathers and scatters 3-vectors, 4-15× slower.
def zero_on_mask(f: np.ndarray, mask: np.ndarray):
    """``f[mask] = 0`` in place for an (H, W, 3) float32 ``f`` and (H, W) bool ``mask``."""
    if not (f.dtype == np.float32 and f.flags.c_contiguous):
        f[mask] = 0.0
        return
    # AND with all-zero bits writes +0.0 whatever the value (x − x would not, for inf)
    out = cv2.bitwise_and(f, (0.0, 0.0, 0.0, 0.0), dst=f, mask=_cv_mask(mask))
    if out is not f:
        f[...] = out


def _cv_mask(mask: np.ndarray) -> np.ndarray:
    """A bool mask as the 8-bit mask OpenCV takes (a view when contiguous)."""
    return np.ascontiguousarray(mask).view(np.uint8)
