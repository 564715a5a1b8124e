"""The hierarchical Poisson vector graphic (PVG): primitives of three levels.

Coordinates
-----------
Points are ``(x, y)`` in pixels of the PVG's own ``width`` × ``height`` grid:
``x`` grows to the right, ``y`` downwards, and the centre of pixel
``image[row, col]`` is the point ``(x=col, y=row)``.  The image therefore
covers ``[-0.5, width - 0.5] × [-0.5, height - 0.5]``.  Rendering at
``scale = s`` maps a point ``p`` to ``(p + 0.5)·s − 0.5``.

Levels
------
- **base** – :class:`Curve`: two-sided diffusion curves (Dirichlet colours).
- **middle** – :class:`Region` (:mod:`pvgcl.region`): highlight / shadow
  lights (paper §5.1).
- **top** – :class:`Field`: per-pixel Laplacian fields ``"fine"`` (fPR) and
  ``"residual"`` (rPR).

Every edit goes through a public method or property so that the per-level
change counter (:meth:`HierarchicalPVG.version`) moves and a
:class:`pvgcl.Renderer` knows what to re-upload.  Arrays handed out are
read-only views for the same reason.
"""
from __future__ import annotations


import numpy as np

from ._validate import (MAX_COEFFICIENT, MAX_FIELD_VALUE, as_colors, as_number,  # noqa: F401
                        as_points, check_size)
from .errors import InputError
from .primitive import Primitive as _Primitive  # module-local names of the shared helpers
from .primitive import choice as _choice
from .primitive import readonly as _readonly
from .primitive import shift as _shift
from .region import (BLEND_MODES, DEFAULT_AMPLITUDE, DEFAULT_DELTA_FRACTION,  # noqa: F401
                     DEFAULT_FEATHER_FRACTION, PROFILES, REGION_KINDS, Region, default_delta,
                     default_feather, shadow_amplitude)

LEVELS = ("base", "middle", "top")
FIELD_NAMES = ("fine", "residual")
#: Semantic labels the vectorizer assigns; any other string is allowed too.
CURVE_LABELS = ("background", "skin", "hair", "eye", "brow", "nose", "lip", "mouth",
                "ear", "neck", "cloth", "hat", "eyeglasses", "earring", "necklace")


class Curve(_Primitive):
    """A two-sided diffusion curve: a polyline with a colour on each side.

    Parameters
    ----------
    points : (N, 2) array_like of float
        Vertices ``(x, y)`` in pixels, N ≥ 2.  A curve whose last vertex equals
        its first is closed.
    left, right : (3,) or (N, 3) array_like of float in [0, 1]
        Colour on each side, one RGB for the whole curve or one per vertex,
        linearly interpolated along the curve.  *Left* is the side on your left
        when walking from the first vertex to the last in image coordinates
        (``y`` down), i.e. along the normal ``(dy, −dx)``.
    label : str, optional
        Semantic part the curve outlines (``"hair"``, ``"skin"``, ``"eye"``,
        …) for semantic edits.
    side_labels : (str or None, str or None), optional
        The part on each side, ``(left, right)``: a hairline curve is
        ``("hair", "background")`` or ``("hair", "skin")``, so a colour edit
        of the hair changes only the hair side.  ``None`` for a side means
        "same as ``label``".
    in_mask : bool
        Whether the curve lies in the DC mask I_m (paper §4): the
        illumination-free subset used for colour and light edits.
    """

    level = "base"

    def __init__(self, points, left, right, label=None, in_mask=True, side_labels=None):
        super().__init__()
        pts = as_points(points)
        if len(pts) < 2:
            raise InputError(f"a curve needs at least 2 points, got {len(pts)}")
        self._points = _readonly(pts)
        self._left = _readonly(as_colors(left, len(pts), "left colours"))
        self._right = _readonly(as_colors(right, len(pts), "right colours"))
        self._label = None if label is None else str(label)
        self._side_labels = self._check_side_labels(side_labels)
        self._in_mask = bool(in_mask)

    @staticmethod
    def _check_side_labels(side_labels):
        if side_labels is None:
            return (None, None)
        try:
            left, right = side_labels
        except (TypeError, ValueError):
            raise InputError(f"side_labels must be a pair (left, right), got {side_labels!r}") from None
        return tuple(None if v is None else str(v) for v in (left, right))

    # -- read-only views ---------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """(N, 2) float64 vertices, read-only."""
        return self._points

    @property
    def left(self) -> np.ndarray:
        """(N, 3) float64 left colours, read-only."""
        return self._left

    @property
    def right(self) -> np.ndarray:
        """(N, 3) float64 right colours, read-only."""
        return self._right

    @property
    def closed(self) -> bool:
        return len(self._points) > 2 and bool(np.all(self._points[0] == self._points[-1]))

    @property
    def length(self) -> float:
        """Polyline length in pixels."""
        return float(np.hypot(*np.diff(self._points, axis=0).T).sum())

    @property
    def label(self):
        return self._label

    @label.setter
    def label(self, value):
        self._label = None if value is None else str(value)
        self._changed()

    @property
    def side_labels(self) -> tuple:
        """``(left, right)`` parts, each falling back to :attr:`label`."""
        return tuple(self._label if v is None else v for v in self._side_labels)

    @side_labels.setter
    def side_labels(self, value):
        self._side_labels = self._check_side_labels(value)
        self._changed()

    @property
    def side_labels_as_given(self) -> tuple:
        """``(left, right)`` as set, None where a side falls back to
        :attr:`label` (what a file stores)."""
        return tuple(self._side_labels)

    @property
    def in_mask(self) -> bool:
        return self._in_mask

    @in_mask.setter
    def in_mask(self, value):
        self._in_mask = bool(value)
        self._changed()

    # -- edits -------------------------------------------------------------
    def set_colors(self, left=None, right=None):
        """Replace the left and/or right colours (one RGB or one per vertex)."""
        n = len(self._points)
        if left is not None:
            self._left = _readonly(as_colors(left, n, "left colours"))
        if right is not None:
            self._right = _readonly(as_colors(right, n, "right colours"))
        self._changed()

    def set_points(self, points, left=None, right=None):
        """Replace the vertices, any number of them (at least 2).

        With the same count the colours stay per vertex.  With another count,
        colours not given are resampled: each new vertex takes the colour the
        old curve had at the same fraction of its length (what the renderer
        interpolates there), so a curve resampled along itself keeps its
        colours.  ``left``/``right`` (one RGB or one per new vertex) replace
        them instead.
        """
        pts = as_points(points)
        if len(pts) < 2:
            raise InputError(f"a curve needs at least 2 points, got {len(pts)}")
        if len(pts) != len(self._points):
            old_t, new_t = _arc_fraction(self._points), _arc_fraction(pts)
            resampled = [np.stack([np.interp(new_t, old_t, c[:, ch]) for ch in range(3)], axis=1)
                         for c in (self._left, self._right)]
            left = resampled[0] if left is None else left
            right = resampled[1] if right is None else right
        n = len(pts)
        new_left = self._left if left is None else _readonly(as_colors(left, n, "left colours"))
        new_right = self._right if right is None else _readonly(
            as_colors(right, n, "right colours"))
        self._points, self._left, self._right = _readonly(pts), new_left, new_right
        self._changed()

    def translate(self, dx: float, dy: float):
        """Move the whole curve by ``(dx, dy)`` pixels."""
        self.set_points(self._points + _shift(dx, dy))

    def __repr__(self):
        return (f"Curve({len(self._points)} points, length {self.length:.1f} px, "
                f"label={self._label!r}, in_mask={self._in_mask})")


def _arc_fraction(points) -> np.ndarray:
    """Each vertex's fraction of the polyline's length, 0 … 1 (by index if it has none)."""
    steps = np.hypot(*np.diff(points, axis=0).T)
    total = steps.sum()
    if total <= 0:
        return np.linspace(0.0, 1.0, len(points))
    return np.concatenate([[0.0], np.cumsum(steps)]) / total


class Field(_Primitive):
    """A top-level per-pixel field (fPR or rPR): pixel-sized Poisson regions.

    A field has two parts.  Off the diffusion-curve pixels it is a Laplacian
    added to ``f``.  On the curve pixels, which are Dirichlet and so take no
    Laplacian, it is a colour offset added to the curves' values: the
    curves carry smooth, editable boundary colours, and the photo's exact
    colours on those pixels are top-level detail like everything else
    (without it base + top misses the photo on every curve pixel).

    Attributes
    ----------
    name : {"fine", "residual"}
    laplacian : (H, W, 3) float32, read-only
        The 5-point Laplacian contributed to the rendered system (renderer
        convention: ``Σ neighbours − deg·u``).
    boundary : (H, W, 3) float32, read-only, or None
        Colour offsets applied on the curve pixels.  It is defined on the
        whole grid so that it survives resampling (``scale ≠ 1``) and small
        curve moves; only its values on the curve pixels matter.
    enabled : bool
        Paper Table 1: fPRs can be switched off (retouching).
    coefficient : float
        Global multiplier (Table 1: "multiplying the Laplacians of all fPRs by
        a global coefficient").
    potential : (H, W, 3) float32, read-only, or None
        Optional: an image whose 5-point Laplacian is ``laplacian`` (e.g. the
        photo or ``I_rh`` the field was made from).  Only the ``.pvg`` writer
        uses it (it stores what the field is the Laplacian of, checked against
        ``laplacian``); it is dropped when the Laplacian changes.
    """

    level = "top"

    def __init__(self, name, laplacian, boundary=None, enabled=True, coefficient=1.0,
                 potential=None):
        super().__init__()
        self.name = _choice(name, FIELD_NAMES, "field name")
        self._laplacian = self._check(laplacian)
        self._boundary = None if boundary is None else self._check(boundary, "boundary")
        if self._boundary is not None and self._boundary.shape != self._laplacian.shape:
            raise InputError(f"field boundary shape {self._boundary.shape} differs from "
                             f"its laplacian {self._laplacian.shape}")
        self._enabled = bool(enabled)
        self._coefficient = self._check_coefficient(coefficient)
        if potential is None or potential is boundary:  # the same image: one read-only copy
            self._potential = None if potential is None else self._boundary
        else:
            self._potential = self._check(potential, "potential")
        if self._potential is not None and self._potential.shape != self._laplacian.shape:
            raise InputError(f"field potential shape {self._potential.shape} differs from "
                             f"its laplacian {self._laplacian.shape}")

    @staticmethod
    def _check(array, part="laplacian"):
        what = {"laplacian": "Laplacian values", "boundary": "colour offsets"}.get(part, "colours")
        try:
            arr = np.asarray(array, dtype=np.float32)
        except (TypeError, ValueError):
            raise InputError(f"a field {part} must be an H×W×3 array of {what}") from None
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise InputError(f"a field {part} must be an H×W×3 array of {what}, got shape {arr.shape}")
        if not Field._within_limit(arr):
            # min and max propagate NaN and ±inf
            largest = max(-float(arr.min()), float(arr.max())) if arr.size else 0.0
            if not np.isfinite(largest):
                raise InputError(f"a field {part} contains NaN or infinite values")
            raise InputError(f"a field {part} must lie within ±{MAX_FIELD_VALUE:g}, got "
                             f"{largest:g}")
        return _readonly(arr)

    @staticmethod
    def _within_limit(arr: np.ndarray) -> bool:
        """Whether every value is finite and within ±MAX_FIELD_VALUE.

        The sum of the magnitudes (OpenCV's L1 norm, accumulated in float64:
        NaN or inf where a value is, and no overflow for float32 values) bounds
        the largest one, so a field whose sum is within the limit takes one
        pass (a Laplacian or an offset field: sums of 10⁴–10⁵ at 1 Mpx); else
        the largest magnitude decides (a second pass)."""
        if arr.size == 0:
            return True
        import cv2
        flat = np.ascontiguousarray(arr).reshape(arr.shape[0], -1)
        total = cv2.norm(flat, cv2.NORM_L1)
        if total <= MAX_FIELD_VALUE:
            return True
        return bool(np.isfinite(total)) and cv2.norm(flat, cv2.NORM_INF) <= MAX_FIELD_VALUE

    @staticmethod
    def _check_coefficient(value):
        return as_number(value, "coefficient", -MAX_COEFFICIENT, MAX_COEFFICIENT)

    laplacian = property(lambda self: self._laplacian)
    boundary = property(lambda self: self._boundary)
    potential = property(lambda self: self._potential)

    @property
    def enabled(self) -> bool:
        return self._enabled

    @enabled.setter
    def enabled(self, value):
        self._enabled = bool(value)
        self._changed()

    @property
    def coefficient(self) -> float:
        return self._coefficient

    @coefficient.setter
    def coefficient(self, value):
        self._coefficient = self._check_coefficient(value)
        self._changed()

    def set_laplacian(self, laplacian):
        arr = self._check(laplacian)
        if arr.shape != self._laplacian.shape:
            raise InputError(f"field shape {arr.shape} differs from {self._laplacian.shape}")
        self._laplacian = arr
        self._potential = None
        self._changed()

    def __repr__(self):
        return f"Field({self.name!r}, enabled={self._enabled}, coefficient={self._coefficient:g})"


class HierarchicalPVG:
    """A portrait as a 3-level Poisson vector graphic.

    Parameters
    ----------
    width, height : int
        Size of the pixel grid the primitives live on.

    Examples
    --------
    >>> pvg = HierarchicalPVG(width=64, height=48)
    >>> c = pvg.add_curve([(5, 5), (60, 40)], left=(1, 0, 0), right=(0, 0, 1), label="skin")
    >>> r = pvg.add_region([(10, 10), (30, 10), (30, 30)], laplacian=(20, 20, 20), kind="highlight")
    >>> len(pvg.curves), len(pvg.regions)
    (1, 1)
    """

    def __init__(self, width: int, height: int):
        self.width, self.height = check_size(width, height)
        self._curves: list[Curve] = []
        self._regions: list[Region] = []
        self._fields: dict[str, Field] = {}
        self._versions = {level: 0 for level in LEVELS}
        self.metadata: dict = {}

    # -- change tracking ---------------------------------------------------
    def note_change(self, level):
        """Move the change counter of ``level`` (primitives call this on edits)."""
        self._versions[level] += 1

    def version(self, level: str) -> int:
        """Change counter of one level (``"base"``, ``"middle"`` or ``"top"``)."""
        return self._versions[_choice(level, LEVELS, "level")]

    @property
    def shape(self):
        """``(height, width)``."""
        return (self.height, self.width)

    # -- read-only collections ---------------------------------------------
    @property
    def curves(self) -> tuple:
        """The base-level diffusion curves, in drawing order."""
        return tuple(self._curves)

    @property
    def regions(self) -> tuple:
        """The middle-level Poisson regions, in blending order (first is lowest)."""
        return tuple(self._regions)

    @property
    def fields(self) -> dict:
        """The top-level fields by name (a copy of the mapping)."""
        return dict(self._fields)

    def _adopt(self, primitive, collection):
        if primitive.owner is not None and primitive.owner is not self:
            raise InputError("this primitive already belongs to another PVG")
        primitive.owner = self
        collection.append(primitive)
        self.note_change(primitive.level)
        return primitive

    # -- base --------------------------------------------------------------
    def add_curve(self, points, left, right, label=None, in_mask=True, side_labels=None) -> Curve:
        """Add a two-sided diffusion curve; see :class:`Curve` for the arguments."""
        curve = Curve(points, left, right, label=label, in_mask=in_mask, side_labels=side_labels)
        return self._adopt(curve, self._curves)

    def remove_curve(self, curve: Curve):
        self._remove(curve, self._curves)

    def curves_by_label(self, *labels, sides=True) -> tuple:
        """The curves of semantic parts, in drawing order.

        Parameters
        ----------
        *labels : str
            Part names (``"lip"``, ``"eye"``, ``"brow"``, ``"nose"``, …); a
            curve matches one of them.
        sides : bool
            Also match curves that have the part on one side only (the outline
            between lip and skin is ``label="skin"``, ``side_labels=("lip",
            "skin")`` at times).

        Returns
        -------
        tuple of Curve
        """
        wanted = {str(name) for name in labels}
        return tuple(c for c in self._curves
                     if c.label in wanted or (sides and wanted.intersection(c.side_labels)))

    # -- middle ------------------------------------------------------------
    def add_region(self, polygon, laplacian=None, kind="highlight", blend=None, opacity=1.0,
                   holes=None, delta=None, label=None, origin=None, amplitude=None, feather=None,
                   profile="soft") -> Region:
        """Add a light; see :class:`Region`.

        With the defaults it is a soft light: a peak change of
        ``amplitude`` colour units (default ±:data:`DEFAULT_AMPLITUDE`)
        falling off over ``feather`` pixels (default 20 % of the polygon's
        bounding-box diagonal).  ``blend=None`` picks linear dodge for
        highlights and linear burn for shadows, the paper's light-editing modes.
        """
        if blend is None:
            blend = "dodge" if kind == "highlight" else "burn"
        region = Region(polygon, laplacian, kind=kind, blend=blend, opacity=opacity,
                        holes=holes, delta=delta, label=label, origin=origin,
                        amplitude=amplitude, feather=feather, profile=profile)
        return self._adopt(region, self._regions)

    def regions_by(self, kind=None, label=None) -> tuple:
        """The regions of one ``kind`` (``"highlight"``/``"shadow"``) and/or
        facial part ``label`` (``"skin"``, ``"nose"``, …); None matches any."""
        if kind is not None:
            _choice(kind, REGION_KINDS, "kind")
        return tuple(r for r in self._regions
                     if (kind is None or r.kind == kind) and (label is None or r.label == label))

    def regions_at(self, x: float, y: float, min_share: float = 0.25) -> tuple:
        """The regions whose light reaches ``(x, y)``, strongest there first.

        A soft light counts where its profile ``m̂`` is at least ``min_share``
        of its peak; a mesa where the point lies in Ω.
        """
        from .middle_level import light_share_at
        hits = []
        for region in self._regions:
            share = light_share_at(region, x, y)
            if share >= min_share:
                hits.append((share, region))
        hits.sort(key=lambda item: -item[0])
        return tuple(r for _, r in hits)

    def remove_region(self, region: Region):
        self._remove(region, self._regions)

    def _remove(self, primitive, collection):
        for i, item in enumerate(collection):
            if item is primitive:
                del collection[i]
                primitive.owner = None
                self.note_change(primitive.level)
                return
        raise InputError(f"{primitive!r} is not part of this PVG")

    # -- top ---------------------------------------------------------------
    def set_field(self, name: str, laplacian, boundary=None, enabled=True, coefficient=1.0,
                  potential=None) -> Field:
        """Set a top-level field (``"fine"`` = fPR, ``"residual"`` = rPR).

        ``laplacian`` is H×W×3 on this PVG's grid, in the renderer's 5-point
        convention; ``boundary`` (optional, H×W×3) the colour offsets on the
        curve pixels; ``potential`` (optional, H×W×3) an image whose Laplacian
        is ``laplacian``, which makes the saved file compact (see :class:`Field`).
        """
        field = Field(name, laplacian, boundary=boundary, enabled=enabled, coefficient=coefficient,
                      potential=potential)
        if field.laplacian.shape[:2] != self.shape:
            raise InputError(f"field {name!r} has shape {field.laplacian.shape[:2]}, "
                             f"the PVG is {self.height}×{self.width}")
        old = self._fields.get(name)
        if old is not None:
            old.owner = None
        field.owner = self
        self._fields[name] = field
        self.note_change("top")
        return field

    def remove_field(self, name: str):
        field = self._fields.pop(_choice(name, FIELD_NAMES, "field name"), None)
        if field is None:
            raise InputError(f"this PVG has no {name!r} field")
        field.owner = None
        self.note_change("top")

    # -- copies ------------------------------------------------------------
    def copy(self) -> "HierarchicalPVG":
        """An independent copy: edits of either leave the other as it is.

        Primitives are copied; their arrays are read-only, so the copies
        share them (nothing can change them in place); metadata is deep-copied.
        """
        import copy as _copy
        twin = HierarchicalPVG(self.width, self.height)
        twin.metadata = _copy.deepcopy(self.metadata)
        for prim in self._curves:
            twin._adopt(prim.detached_copy(), twin._curves)
        for prim in self._regions:
            twin._adopt(prim.detached_copy(), twin._regions)
        for name, field in self._fields.items():
            clone = field.detached_copy()
            clone.owner = twin
            twin._fields[name] = clone
        twin._versions = dict(self._versions)
        return twin

    # -- summaries ---------------------------------------------------------
    def counts(self) -> dict:
        """Primitive counts per kind: dc, hpr, spr, fpr, rpr (fields: 0 or 1)."""
        return {
            "dc": len(self._curves),
            "dc_in_mask": sum(c.in_mask for c in self._curves),
            "hpr": sum(r.kind == "highlight" for r in self._regions),
            "spr": sum(r.kind == "shadow" for r in self._regions),
            "fpr": int("fine" in self._fields),
            "rpr": int("residual" in self._fields),
        }

    def __repr__(self):
        c = self.counts()
        return (f"HierarchicalPVG({self.width}×{self.height}: {c['dc']} curves, "
                f"{c['hpr']} hPR, {c['spr']} sPR, fields={sorted(self._fields)})")
