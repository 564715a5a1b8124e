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
- **middle** – :class:`Region`: highlight / shadow Poisson regions (paper §5.1).
- **top** – :class:`Field`: per-pixel Laplacian fields ``"fine"`` (fPR) and
  ``"residual"`` (rPR).

Every edit goes through a public method or property so that the per-level
change counter (:meth:`HierarchicalPVG.version`) moves and a
:class:`pvgcl.Renderer` knows what to re-upload.  Arrays handed out are
read-only views for the same reason.
"""
from __future__ import annotations


import cv2
import numpy as np

from ._validate import (MAX_COEFFICIENT, MAX_COORDINATE, MAX_FIELD_VALUE, MAX_REGION_LAPLACIAN, as_colors,
                        as_number, as_points, as_triple, check_size)
from .errors import InputError

LEVELS = ("base", "middle", "top")
REGION_KINDS = ("highlight", "shadow")
BLEND_MODES = ("alpha", "dodge", "burn")
#: Region profiles: a soft light (feathered polygon) or the paper's mesa.
PROFILES = ("soft", "mesa")
#: A new soft light's peak change in colour units (highlights +, shadows −).
DEFAULT_AMPLITUDE = 0.08
#: A soft light's default falloff σ, as a fraction of its bounding-box diagonal.
DEFAULT_FEATHER_FRACTION = 0.2
FIELD_NAMES = ("fine", "residual")
#: Semantic labels the vectorizer assigns; any other string is allowed too.
CURVE_LABELS = ("background", "skin", "hair", "eye", "brow", "nose", "lip", "mouth",
                "ear", "neck", "cloth", "hat", "eyeglasses", "earring", "necklace")
#: Default shrink distance δ of a region, as a fraction of its bounding-box diagonal.
DEFAULT_DELTA_FRACTION = 0.05


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


def _shift(dx, dy) -> np.ndarray:
    return np.array([as_number(dx, "dx"), as_number(dy, "dy")], dtype=np.float64)


def _choice(value, allowed, name):
    if value not in allowed:
        raise InputError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


class _Primitive:
    """Something that belongs to one level of one PVG and reports its edits."""

    level = ""

    def __init__(self):
        self._owner = None

    def _changed(self):
        if self._owner is not None:
            self._owner._bump(self.level)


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


class Region(_Primitive):
    """A middle-level Poisson region: one editable light (paper §5.1).

    A region is a closed polygon Ω (with optional holes) plus a few numbers.
    It carries a *light image* ``g`` whose 5-point Laplacian it adds to the
    rendered system; ``g`` has compact support, so its Laplacian sums to zero
    and its effect stays local.  Two profiles:

    - ``"soft"`` (default): ``g = amplitude · m̂`` with ``m̂ = G_σ * 1_Ω``
      normalised to a peak of 1, the polygon's indicator blurred by a Gaussian
      of standard deviation ``feather`` (σ, pixels; truncated at 3σ).
      ``amplitude`` is the peak brightness change per channel in colour
      units (+0.1 brightens the light's centre by 0.1 of full scale).  The
      region also adds ``g`` to the diffusion-curve pixels it covers, so the
      rendered change is exactly ``g``: scaling, moving and removing the
      light scale, move and remove exactly that change.
    - ``"mesa"`` (the paper's): integral Laplacian ``P`` on Ω′ (Ω shrunk by
      ``delta``) and ``−P`` spread evenly on the ring Ω∖Ω′.

    Sign convention (the paper's): ``P > 0`` brightens (highlights), ``P < 0``
    darkens (shadows).  The paper's Laplacian is the negative of the
    renderer's 5-point operator ``Σ neighbours − deg·u``, so a mesa adds
    ``−P/|Ω′|`` per pixel of Ω′ and ``+P/|Ω∖Ω′|`` per pixel of the ring to
    the rasterized ``laplacian``.  For a soft light ``P = amplitude · κ`` with
    ``κ = Σ max(−Δ₅ m̂, 0)`` (pixels⁰: the flux of ``m̂`` out of the set where it
    is concave), which :attr:`laplacian`, :meth:`set_laplacian` and the
    ``laplacian=`` argument convert.

    Parameters
    ----------
    polygon : (N, 2) array_like
        Outer boundary, ``(x, y)`` pixels, N ≥ 3, implicitly closed.
    laplacian : (3,) array_like, optional
        Integral Laplacian ``P`` (colour units, a sum over pixels).  Required
        for a mesa; for a soft light converted to ``amplitude``.
    kind : {"highlight", "shadow"}
    blend : {"alpha", "dodge", "burn"}
        How the region composes with what lies beneath (paper Eqs. 3–5).
    opacity : float in [0, 1]
    holes : list of (M, 2) array_like, optional
    delta : float, optional
        Mesa shrink distance in pixels; default 5 % of the bounding-box diagonal.
    label : str, optional
        Facial part under the light (``"skin"``, ``"nose"``, …).
    origin : dict, optional
        The state the vectorizer extracted (``profile``, ``polygon``,
        ``holes``, ``opacity`` and ``amplitude``/``feather`` or
        ``laplacian``/``delta``).  When the top level is rendered with the
        middle level, the origin's contribution is taken out of the top level
        so that an unedited PVG still reproduces the photo and only edits
        show (see :func:`pvgcl.rasterize`).  ``None`` for regions a user adds.
    amplitude : (3,) array_like or float, optional
        Soft lights: peak change per channel in colour units.  Default
        :data:`DEFAULT_AMPLITUDE` (negated for shadows).
    feather : float, optional
        Soft lights: Gaussian falloff σ in pixels; default
        :data:`DEFAULT_FEATHER_FRACTION` of the bounding-box diagonal.
    profile : {"soft", "mesa"}
    """

    level = "middle"

    def __init__(self, polygon, laplacian=None, kind="highlight", blend="dodge", opacity=1.0,
                 holes=None, delta=None, label=None, origin=None, amplitude=None, feather=None,
                 profile="soft"):
        super().__init__()
        self._polygon = self._check_polygon(polygon, "polygon")
        self._holes = self._check_holes(holes)
        self._kind = _choice(kind, REGION_KINDS, "kind")
        self._profile = _choice(profile, PROFILES, "profile")
        self._blend = _choice(blend, BLEND_MODES, "blend")
        self._opacity = self._check_opacity(opacity)
        self._delta = self._check_delta(delta, "delta")
        self._feather = self._check_delta(feather, "feather")
        self._label = None if label is None else str(label)
        self._kappa = None
        self._laplacian = self._amplitude = None
        if self._profile == "mesa":
            if amplitude is not None or laplacian is None:
                raise InputError("a mesa region takes laplacian= (its integral P), not amplitude=")
            self._laplacian = _readonly(as_triple(laplacian, "laplacian", MAX_REGION_LAPLACIAN))
        elif laplacian is not None and amplitude is not None:
            raise InputError("give a soft light's strength as amplitude= or as laplacian=, not both")
        elif laplacian is not None:
            self._amplitude = _readonly(as_triple(laplacian, "laplacian", MAX_REGION_LAPLACIAN) / self.kappa)
        else:
            if amplitude is None:
                amplitude = DEFAULT_AMPLITUDE * (1.0 if self._kind == "highlight" else -1.0)
            self._amplitude = _readonly(as_triple(amplitude, "amplitude", MAX_REGION_LAPLACIAN))
        self._origin = None if origin is None else self._check_origin(origin)

    @staticmethod
    def _check_polygon(polygon, name):
        pts = as_points(polygon, name)
        if len(pts) < 3:
            raise InputError(f"a region {name} needs at least 3 points, got {len(pts)}")
        return _readonly(pts)

    @classmethod
    def _check_holes(cls, holes) -> tuple:
        if holes is None:
            return ()
        if isinstance(holes, (str, bytes)) or not hasattr(holes, "__iter__"):
            raise InputError(f"holes must be a list of N×2 polygons, got {type(holes).__name__}")
        return tuple(cls._check_polygon(h, "hole") for h in holes)

    @staticmethod
    def _check_opacity(value):
        return as_number(value, "opacity", 0.0, 1.0)

    @staticmethod
    def _check_delta(value, name="delta"):
        if value is None:
            return None
        return as_number(value, f"{name} (pixels)", 0.0, MAX_COORDINATE, low_open=True)

    def _check_origin(self, origin):
        try:
            profile = _choice(origin.get("profile", "mesa"), PROFILES, "origin profile")
            state = {
                "profile": profile,
                "polygon": self._check_polygon(origin["polygon"], "origin polygon"),
                "holes": tuple(self._check_polygon(h, "origin hole")
                               for h in (origin.get("holes") or ())),
                "opacity": self._check_opacity(origin.get("opacity", 1.0)),
            }
            if profile == "mesa":
                state["laplacian"] = _readonly(as_triple(origin["laplacian"], "origin laplacian", MAX_REGION_LAPLACIAN))
                state["delta"] = self._check_delta(origin.get("delta"))
            else:
                state["amplitude"] = _readonly(as_triple(origin["amplitude"], "origin amplitude", MAX_REGION_LAPLACIAN))
                state["feather"] = self._check_delta(origin.get("feather"), "origin feather")
            return state
        except (KeyError, TypeError, AttributeError):
            raise InputError("origin must be a dict with 'polygon' and 'laplacian' (mesa) or "
                             "'amplitude' (soft), and optionally 'profile', 'holes', 'opacity', "
                             "'delta', 'feather'") from None

    # -- read-only views ---------------------------------------------------
    polygon = property(lambda self: self._polygon, doc="(N, 2) outer boundary, read-only.")
    holes = property(lambda self: self._holes, doc="Tuple of (M, 2) hole boundaries.")
    kind = property(lambda self: self._kind)
    profile = property(lambda self: self._profile, doc='"soft" or "mesa".')
    origin = property(lambda self: self._origin, doc="Extracted state, or None.")
    amplitude = property(lambda self: self._amplitude,
                         doc="(3,) peak change in colour units (soft lights; None for a mesa).")

    @property
    def laplacian(self) -> np.ndarray:
        """(3,) integral Laplacian P (for a soft light ``amplitude · κ``)."""
        if self._profile == "mesa":
            return self._laplacian
        return _readonly(self._amplitude * self.kappa)

    @property
    def kappa(self) -> float:
        """``P / amplitude`` of a soft light: ``Σ max(−Δ₅ m̂, 0)`` of its unit profile."""
        if self._kappa is None:
            from .light import soft_kappa
            self._kappa = soft_kappa(self._polygon, self._holes, self.feather)
        return self._kappa

    @property
    def delta(self) -> float:
        """Mesa shrink distance δ in pixels (explicit, or 5 % of the bounding-box diagonal)."""
        if self._delta is not None:
            return self._delta
        return default_delta(self._polygon)

    @property
    def feather(self) -> float:
        """Soft falloff σ in pixels (explicit, or a fraction of the bounding-box diagonal)."""
        if self._feather is not None:
            return self._feather
        return default_feather(self._polygon)

    def state(self) -> tuple:
        """What the rendered pattern depends on, besides opacity and blend:
        ``("soft", polygon, holes, amplitude, feather)`` or
        ``("mesa", polygon, holes, P, delta)``."""
        if self._profile == "mesa":
            return ("mesa", self._polygon, self._holes, self._laplacian, self.delta)
        return ("soft", self._polygon, self._holes, self._amplitude, self.feather)

    def origin_state(self):
        """:meth:`state` of the extracted origin, or None."""
        o = self._origin
        if o is None:
            return None
        if o["profile"] == "mesa":
            delta = o["delta"] if o["delta"] is not None else default_delta(o["polygon"])
            return ("mesa", o["polygon"], o["holes"], o["laplacian"], delta)
        feather = o["feather"] if o["feather"] is not None else default_feather(o["polygon"])
        return ("soft", o["polygon"], o["holes"], o["amplitude"], feather)
    @property
    def feather_as_given(self):
        """σ as set, or None when the default (:func:`default_feather`) applies."""
        return self._feather

    @property
    def delta_as_given(self):
        """δ as set, or None when the default (:func:`default_delta`) applies
        (what a file stores)."""
        return self._delta

    @property
    def blend(self):
        return self._blend

    @blend.setter
    def blend(self, value):
        self._blend = _choice(value, BLEND_MODES, "blend")
        self._changed()

    @property
    def opacity(self) -> float:
        return self._opacity

    @opacity.setter
    def opacity(self, value):
        self._opacity = self._check_opacity(value)
        self._changed()

    @property
    def label(self):
        return self._label

    @label.setter
    def label(self, value):
        self._label = None if value is None else str(value)
        self._changed()

    # -- edits -------------------------------------------------------------
    def set_laplacian(self, laplacian):
        """Set the integral Laplacian P (three numbers, or one for all channels)."""
        p = as_triple(laplacian, "laplacian", MAX_REGION_LAPLACIAN)
        if self._profile == "mesa":
            self._laplacian = _readonly(p)
        else:
            self._amplitude = _readonly(p / self.kappa)
        self._changed()

    def set_amplitude(self, amplitude):
        """Set a soft light's peak change per channel (colour units)."""
        if self._profile == "mesa":
            raise InputError("a mesa region has no amplitude; use set_laplacian")
        self._amplitude = _readonly(as_triple(amplitude, "amplitude", MAX_REGION_LAPLACIAN))
        self._changed()

    def scale_laplacian(self, factor: float):
        """Multiply the light by ``factor`` (0 removes it, 2 doubles it)."""
        factor = as_number(factor, "factor")
        with np.errstate(over="ignore"):       # an overflow is refused by the setter
            if self._profile == "mesa":
                self.set_laplacian(self._laplacian * factor)
            else:
                self.set_amplitude(self._amplitude * factor)

    def set_polygon(self, polygon, holes=None, delta=None, feather=None):
        """Replace the geometry (``holes=None`` keeps no holes); a soft light
        keeps its amplitude, a mesa its P."""
        self._polygon = self._check_polygon(polygon, "polygon")
        self._holes = self._check_holes(holes)
        self._delta = self._check_delta(delta)
        self._feather = self._check_delta(feather, "feather")
        self._kappa = None
        self._changed()

    def set_feather(self, feather):
        """Set a soft light's falloff σ in pixels (None: the default)."""
        self._feather = self._check_delta(feather, "feather")
        self._kappa = None
        self._changed()

    def translate(self, dx: float, dy: float):
        """Move the region by ``(dx, dy)`` pixels."""
        shift = _shift(dx, dy)
        self._polygon = self._check_polygon(self._polygon + shift, "polygon")
        self._holes = tuple(self._check_polygon(h + shift, "hole") for h in self._holes)
        self._changed()

    def contains(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies in Ω (inside the outer polygon, outside the holes)."""
        def inside(ring):
            return cv2.pointPolygonTest(ring.astype(np.float32).reshape(-1, 1, 2),
                                        (float(x), float(y)), False) >= 0
        return inside(self._polygon) and not any(inside(h) for h in self._holes)

    def __repr__(self):
        if self._profile == "mesa":
            strength = f"P={self._laplacian.round(3).tolist()}"
        else:
            strength = f"amplitude={self._amplitude.round(4).tolist()}, feather={self.feather:.3g}"
        return (f"Region({self._kind}, {self._profile}, {len(self._polygon)} points, {strength}, "
                f"blend={self._blend!r}, opacity={self._opacity:g})")


def default_delta(polygon) -> float:
    """5 % of the diagonal of the polygon's bounding box, at least one pixel."""
    span = np.ptp(np.asarray(polygon, dtype=np.float64), axis=0)
    return max(1.0, DEFAULT_DELTA_FRACTION * float(np.hypot(*span)))


def default_feather(polygon) -> float:
    """A soft light's default σ: :data:`DEFAULT_FEATHER_FRACTION` of the
    polygon's bounding-box diagonal, at least one pixel."""
    span = np.ptp(np.asarray(polygon, dtype=np.float64), axis=0)
    return max(1.0, DEFAULT_FEATHER_FRACTION * float(np.hypot(*span)))


def shadow_amplitude(fraction, colour) -> np.ndarray:
    """A soft shadow's amplitude that darkens ``colour`` (the skin beneath,
    RGB in [0, 1]) by ``fraction`` at its centre: ``−fraction · colour``
    (shading multiplies the albedo, so each channel drops in proportion)."""
    return -float(fraction) * as_triple(colour, "colour")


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
        if not np.all(np.isfinite(arr)):
            raise InputError(f"a field {part} contains NaN or infinite values")
        if arr.size and float(np.abs(arr).max()) > MAX_FIELD_VALUE:
            raise InputError(f"a field {part} must lie within ±{MAX_FIELD_VALUE:g}, got "
                             f"{float(np.abs(arr).max()):g}")
        return _readonly(arr)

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
    def _bump(self, level):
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
        if primitive._owner is not None and primitive._owner is not self:
            raise InputError("this primitive already belongs to another PVG")
        primitive._owner = self
        collection.append(primitive)
        self._bump(primitive.level)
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
                primitive._owner = None
                self._bump(primitive.level)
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
            old._owner = None
        field._owner = self
        self._fields[name] = field
        self._bump("top")
        return field

    def remove_field(self, name: str):
        field = self._fields.pop(_choice(name, FIELD_NAMES, "field name"), None)
        if field is None:
            raise InputError(f"this PVG has no {name!r} field")
        field._owner = None
        self._bump("top")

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
            twin._adopt(_clone(prim), twin._curves)
        for prim in self._regions:
            twin._adopt(_clone(prim), twin._regions)
        for name, field in self._fields.items():
            clone = _clone(field)
            clone._owner = twin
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


def _clone(primitive):
    """A shallow copy of a primitive, owned by nobody (its arrays are read-only)."""
    import copy as _copy
    clone = _copy.copy(primitive)
    clone._owner = None
    if isinstance(primitive, Region) and primitive._origin is not None:
        clone._origin = dict(primitive._origin)
    return clone

