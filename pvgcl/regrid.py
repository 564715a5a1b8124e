"""The top-level fields on a new pixel grid: a scaled render or a warp.

A top-level field is a per-pixel Laplacian ``f`` plus colour offsets on the
curve pixels (:class:`pvgcl.model.Field`).  Resampling ``f`` itself is wrong
on any other grid: a Laplacian is a second difference, so interpolating it
blurs every detail, and the offsets belong to the curve pixels of the old
grid.  What survives a change of grid is what the field *encodes*:

- its **potential** ``φ`` with ``Δφ = f − m`` (exact, by the DCT of
  :func:`pvgcl.io.pvgfile.field_potential`), an image like any other;
- for the fine field (``fPR``), its offsets: the image ``I − I_rh`` on the
  whole grid (:mod:`pvgcl.vectorization.fields`);
- for the residual field (``rPR``), whose offsets ``I_rh − values`` are
  relative to the curves' colours: the constant ``c`` that makes ``φ + c``
  the target ``values + offsets`` on the curve pixels, and what is left,
  ``δ = values + offsets − φ − c`` (zero for an unedited vectorized
  portrait; a curve colour edit shows there), extended from each curve side
  separately so that one side's change never lands on the other.

On the new grid (:class:`Resize` for ``render(scale=s)``, :class:`Remap` for a
deformation) the potential is resampled and its 5-point Laplacian taken
there; the new curve pixels get the resampled target minus the new curves'
colours.  Base + top then renders the resampled photo: a 2× render is the
photo upsampled, and a warp is the warped photo, with no seam at the curves.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from .laplacian import laplacian_numpy

#: Back-projection steps of :class:`Resize`'s enlargement (one takes the
#: FLIP of a 2× upscale of area-downsampled portraits 10–17 % below
#: Lanczos's; more steps change < 2 % and start to ring).
BACK_PROJECTION_STEPS = 1


@dataclass
class FieldSource:
    """What one field encodes, on the PVG's own grid (see the module doc).

    Attributes
    ----------
    phi : (H, W, 3) float32
        Potential, ``Δφ = laplacian − mean``.
    mean : (3,) float64
        The Laplacian's mean (its constant part).
    boundary : (H, W, 3) float32 or None
        Fine field: the offsets as they are (an image on the whole grid).
    offset : (3,) float32 or None
        Residual field: ``c``, the target on the curve pixels is ``φ + c + δ``.
    detail : tuple of two (H, W, 3) float32, or None
        Residual field: ``δ`` extended from the left and from the right
        sides' curve pixels.
    """

    phi: np.ndarray
    mean: np.ndarray
    boundary: np.ndarray = None
    offset: np.ndarray = None
    detail: tuple = None


class Resize:
    """The grid of a render at another scale: images are resized.

    Enlargements use Lanczos interpolation plus :data:`BACK_PROJECTION_STEPS`
    of back-projection (the result's area average is the input again),
    reductions area averaging.
    """

    def __init__(self, shape):
        self.shape = tuple(shape)

    def laplacian_factor(self, source_shape):
        """Per-pixel Laplacian of a constant-Laplacian part: ``1/s²``."""
        return (source_shape[0] / self.shape[0]) * (source_shape[1] / self.shape[1])

    def smooth(self, image):
        h, w = self.shape
        src = np.ascontiguousarray(image, dtype=np.float32)
        if h <= src.shape[0] and w <= src.shape[1]:
            return cv2.resize(src, (w, h), interpolation=cv2.INTER_AREA)
        out = cv2.resize(src, (w, h), interpolation=cv2.INTER_LANCZOS4)
        back = src.shape[1::-1]
        for _ in range(BACK_PROJECTION_STEPS):
            error = src - cv2.resize(out, back, interpolation=cv2.INTER_AREA)
            out += cv2.resize(error, (w, h), interpolation=cv2.INTER_LANCZOS4)
        return out

    def linear(self, image):
        h, w = self.shape
        return cv2.resize(np.ascontiguousarray(image, dtype=np.float32), (w, h),
                          interpolation=cv2.INTER_LINEAR)


class Remap:
    """A warp: the new pixel ``(x, y)`` takes the old image at ``(map_x, map_y)``.

    Parameters
    ----------
    map_x, map_y : (H, W) float32
        Source coordinates (pixels of the old grid) of every new pixel, i.e.
        the inverse of the deformation.
    """

    def __init__(self, map_x, map_y):
        self.map_x = np.ascontiguousarray(map_x, dtype=np.float32)
        self.map_y = np.ascontiguousarray(map_y, dtype=np.float32)
        self.shape = self.map_x.shape

    def laplacian_factor(self, source_shape):
        return 1.0

    def _remap(self, image, interpolation):
        return cv2.remap(np.ascontiguousarray(image, dtype=np.float32), self.map_x, self.map_y,
                         interpolation, borderMode=cv2.BORDER_REPLICATE)

    def smooth(self, image):
        return self._remap(image, cv2.INTER_CUBIC)

    def linear(self, image):
        return self._remap(image, cv2.INTER_LINEAR)


_SOURCES = weakref.WeakKeyDictionary()


def field_sources(pvg, names=None) -> dict:
    """:class:`FieldSource` of each field of ``pvg`` (all, or those in ``names``).

    Cached per PVG until its base or top level changes (the residual's
    offsets are relative to the curves' colours).
    """
    from .io.pvgfile import field_potential
    from .rasterize import rasterize_base

    key = (pvg.version("base"), pvg.version("top"))
    cached = _SOURCES.get(pvg)
    if cached is None or cached[0] != key:
        cached = _SOURCES[pvg] = (key, {})
    store = cached[1]
    base = None
    for name, field in pvg.fields.items():
        if (names is not None and name not in names) or name in store:
            continue
        phi, mean = field_potential(field.laplacian, dtype=np.float32)
        source = FieldSource(np.ascontiguousarray(phi, dtype=np.float32), mean)
        if field.boundary is not None and name == "fine":
            source.boundary = field.boundary
        elif field.boundary is not None:
            if base is None:
                base = rasterize_base(pvg, 1.0, sides=True)
            source.offset, source.detail = _relative_target(phi, field.boundary, *base)
        store[name] = source
    return {n: s for n, s in store.items() if names is None or n in names}


def _relative_target(phi, boundary, mask, values, sides):
    """``c`` and the per-side ``δ`` of a boundary relative to the curve colours."""
    from .rasterize import LEFT_SIDE, RIGHT_SIDE
    from .vectorization.fields import nearest_fill

    if not mask.any():
        zero = np.zeros_like(phi)
        return np.zeros(3, np.float32), (zero, zero)
    rest = (values + boundary - phi)[mask]
    offset = np.median(rest, axis=0).astype(np.float32)
    detail = np.zeros_like(phi)
    detail[mask] = rest - offset
    left, right = (sides & LEFT_SIDE) > 0, (sides & RIGHT_SIDE) > 0
    return offset, (nearest_fill(detail, left if left.any() else mask),
                    nearest_fill(detail, right if right.any() else mask))


def regrid_laplacian(source: FieldSource, grid) -> np.ndarray:
    """The field's Laplacian on the new grid: ``Δ(grid(φ)) + mean·factor``, (h, w, 3) float32."""
    lap = laplacian_numpy(grid.smooth(source.phi))
    factor = grid.laplacian_factor(source.phi.shape[:2])
    lap += (source.mean * factor).astype(np.float32)
    return lap


def regrid_boundary(source: FieldSource, grid, mask, values, sides):
    """The field's curve-pixel offsets on the new grid (meaningful on ``mask``).

    Parameters
    ----------
    source : FieldSource
    grid : Resize or Remap
    mask, values, sides : the new grid's base level
        (:func:`pvgcl.rasterize.rasterize_base` with ``sides=True``).

    Returns
    -------
    (h, w, 3) float32 or None (a field without offsets)
    """
    from .rasterize import LEFT_SIDE, RIGHT_SIDE

    if source.boundary is not None:
        return grid.smooth(source.boundary)
    if source.offset is None:
        return None
    target = grid.smooth(source.phi)
    target += source.offset
    left, right = (grid.linear(d) for d in source.detail)
    has_left, has_right = (sides & LEFT_SIDE) > 0, (sides & RIGHT_SIDE) > 0
    both = (has_left & has_right)[..., None]
    target += np.where(both, 0.5 * (left + right), np.where(has_right[..., None], right, left))
    target -= values
    target[~mask] = 0.0
    return target
