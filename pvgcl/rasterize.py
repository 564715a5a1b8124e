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
   its support with its pattern ``p`` (a soft light: ``Δ₅ g`` of its light
   image ``g``; a mesa: ``−P/|Ω′|`` on Ω′, ``+P/|Ω∖Ω′|`` on the ring) and
   opacity α (:mod:`pvgcl.middle_level`):

   - ``"dodge"`` (paper Eq. 4) and ``"burn"`` (Eq. 5): ``f ← f + α·p``, and a
     soft light adds ``α·g`` to the values on the mask, so the render changes
     by exactly ``α·g``.  The two modes are the same operation in the
     Laplacian domain (``Δ1 = 0``); the mode records the intent (dodge
     brightens with ``P > 0``, burn darkens with ``P < 0``).
   - ``"alpha"`` (Eq. 3): ``f ← (1 − α)·f + α·p`` on the support; outside it
     and on the mask unchanged.

The base level gives the mask and its values; ``f`` is zero on the mask.
The rendered top-level fields also add ``Σ coefficient·field.boundary`` to the
values on the mask (see :class:`~pvgcl.model.Field`): with both fields an
unedited vectorized portrait renders the photo on the curve pixels too.

Curves are rasterized per side (:mod:`pvgcl.base_level`, re-exported
here); the render grid is :mod:`pvgcl.render_grid`'s.
"""
from __future__ import annotations

import hashlib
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
from .model import HierarchicalPVG
from .render_grid import (MAX_RENDER_COORDINATE, POLY_SHIFT, scaled_shape,  # noqa: F401
                          to_render_coords)
from .middle_level import (RegionPattern, apply_middle, changed_box_between,  # noqa: F401
                           has_lights, light_share_at, region_pattern, rendered_regions,
                           soft_pattern, state_pattern)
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
        self._lights = None         # (H, W, 3) soft lights' images for the mask, or None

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
        lights = None if self._lights is None else self._lights.reshape(-1, 3)[self.base.index]
        values_for = ValuesVersion(self.base.version, None if self._top.offsets is None
                                   else (top_for, self.kinds), _digest(lights))
        if self._values is None or self._values.version != values_for:
            self._values = _ValuesState(values_for, self._mask_values(lights))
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
            self._lights = _zeroed(self._lights, top_f) if has_lights(pvg, self.kinds) else None
            f = apply_middle(self._f_host, pvg, self.kinds, self.scale, cache=self._patterns,
                             log=steps, offsets=self._lights)
        else:
            f = top_f                       # nothing to apply: f is the top level
            self._patterns.clear()          # (as apply_middle prunes unused patterns)
            self._lights = None
        old = self._f
        box = since = None
        if old is not None and old.made_for[0] == vt:
            # With the same top level, the regions that changed bound where f did.
            box, since = changed_box_between(old.steps, steps), old.version
        # f is float32 and contiguous: a view, no copy
        flat = np.ascontiguousarray(f, dtype=np.float32).ravel()
        self._f = _FState((vt, vm), flat, steps, next(_VERSIONS))
        return box, since

    def _mask_values(self, lights) -> np.ndarray:
        """The mask pixels' values: curve colours plus the top level's offsets
        plus ``lights`` (the soft lights' images there, or None)."""
        index = self.base.index
        values = self.base.values.reshape(-1, 3)[index]
        if self._top.offsets is not None:
            values += self._top.offsets.reshape(-1, 3)[index]
        if lights is not None:
            values += lights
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
    """What Dirichlet values are of: the base version, when the top level
    adds offsets the top level's version and the rendered kinds, and when
    soft lights add their images a digest of those on the mask (a light
    edit away from the curves leaves the values as they are)."""

    base: int
    offsets: object = None
    lights: bytes = None


def _digest(lights):
    """A digest of the lights on the mask pixels; None for none or all zero."""
    if lights is None or not lights.any():
        return None
    return hashlib.blake2b(lights.tobytes(), digest_size=16).digest()


def _zeroed(buffer, like):
    """``buffer`` set to zero, or a new zero array when it does not match ``like``."""
    if buffer is None or buffer.shape != like.shape:
        return np.zeros_like(like)
    buffer.fill(0.0)
    return buffer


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
