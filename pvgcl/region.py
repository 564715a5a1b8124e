"""The middle level's primitive: a highlight or shadow light (paper §5.1).

A :class:`Region` is a soft light (a feathered polygon) or the paper's mesa;
its state is what the renderer's patterns depend on (:mod:`pvgcl.middle_level`).
"""
from __future__ import annotations

import cv2
import numpy as np

from ._validate import MAX_COORDINATE, MAX_REGION_LAPLACIAN, as_number, as_points, as_triple
from .errors import InputError
from .primitive import Primitive, choice, readonly, shift

REGION_KINDS = ("highlight", "shadow")
BLEND_MODES = ("alpha", "dodge", "burn")
#: Region profiles: a soft light (feathered polygon) or the paper's mesa.
PROFILES = ("soft", "mesa")
#: A new soft light's peak change in colour units (highlights +, shadows −).
DEFAULT_AMPLITUDE = 0.08
#: A soft light's default falloff σ, as a fraction of its bounding-box diagonal.
DEFAULT_FEATHER_FRACTION = 0.2
#: Default shrink distance δ of a region, as a fraction of its bounding-box diagonal.
DEFAULT_DELTA_FRACTION = 0.05


class Region(Primitive):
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
        self._kind = choice(kind, REGION_KINDS, "kind")
        self._profile = choice(profile, PROFILES, "profile")
        self._blend = choice(blend, BLEND_MODES, "blend")
        self._opacity = self._check_opacity(opacity)
        self._delta = self._check_delta(delta, "delta")
        self._feather = self._check_delta(feather, "feather")
        self._label = None if label is None else str(label)
        self._kappa = None
        self._laplacian = self._amplitude = None
        if self._profile == "mesa":
            if amplitude is not None or laplacian is None:
                raise InputError("a mesa region takes laplacian= (its integral P), not amplitude=")
            self._laplacian = readonly(as_triple(laplacian, "laplacian", MAX_REGION_LAPLACIAN))
        elif laplacian is not None and amplitude is not None:
            raise InputError("give a soft light's strength as amplitude= or as laplacian=, not both")
        elif laplacian is not None:
            self._amplitude = readonly(as_triple(laplacian, "laplacian", MAX_REGION_LAPLACIAN) / self.kappa)
        else:
            if amplitude is None:
                amplitude = DEFAULT_AMPLITUDE * (1.0 if self._kind == "highlight" else -1.0)
            self._amplitude = readonly(as_triple(amplitude, "amplitude", MAX_REGION_LAPLACIAN))
        self._origin = None if origin is None else self._check_origin(origin)

    @staticmethod
    def _check_polygon(polygon, name):
        pts = as_points(polygon, name)
        if len(pts) < 3:
            raise InputError(f"a region {name} needs at least 3 points, got {len(pts)}")
        return readonly(pts)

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
            profile = choice(origin.get("profile", "mesa"), PROFILES, "origin profile")
            state = {
                "profile": profile,
                "polygon": self._check_polygon(origin["polygon"], "origin polygon"),
                "holes": tuple(self._check_polygon(h, "origin hole")
                               for h in (origin.get("holes") or ())),
                "opacity": self._check_opacity(origin.get("opacity", 1.0)),
            }
            if profile == "mesa":
                state["laplacian"] = readonly(as_triple(origin["laplacian"], "origin laplacian", MAX_REGION_LAPLACIAN))
                state["delta"] = self._check_delta(origin.get("delta"))
            else:
                state["amplitude"] = readonly(as_triple(origin["amplitude"], "origin amplitude", MAX_REGION_LAPLACIAN))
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
        return readonly(self._amplitude * self.kappa)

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
        self._blend = choice(value, BLEND_MODES, "blend")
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
            self._laplacian = readonly(p)
        else:
            self._amplitude = readonly(p / self.kappa)
        self._changed()

    def set_amplitude(self, amplitude):
        """Set a soft light's peak change per channel (colour units)."""
        if self._profile == "mesa":
            raise InputError("a mesa region has no amplitude; use set_laplacian")
        self._amplitude = readonly(as_triple(amplitude, "amplitude", MAX_REGION_LAPLACIAN))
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
        offset = shift(dx, dy)
        self._polygon = self._check_polygon(self._polygon + offset, "polygon")
        self._holes = tuple(self._check_polygon(h + offset, "hole") for h in self._holes)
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


    def detached_copy(self):
        clone = super().detached_copy()
        if self._origin is not None:
            clone._origin = dict(self._origin)
        return clone
