"""The top-level fields on a new pixel grid: a scaled render or a warp.

A top-level field is a per-pixel Laplacian ``f`` plus colour offsets on the
curve pixels (:class:`pvgcl.model.Field`).  Resampling ``f`` itself is wrong
on any other grid: a Laplacian is a second difference, so interpolating it
blurs every detail, and the offsets belong to the curve pixels of the old
grid.  What survives a change of grid is what the field *encodes*:

- its **potential** ``φ`` with ``Δφ = f − m`` (the field's own
  :attr:`~pvgcl.model.Field.potential` when it holds, else the exact DCT
  solve of :func:`pvgcl.io.pvgfile.field_potential`), an image like any other;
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

from .laplacian import laplacian_host


#: Back-projection steps of :class:`Resize`'s enlargement (one takes the
#: FLIP of a 2× upscale of area-downsampled portraits 10–17 % below
#: Lanczos's; more steps change < 2 % and start to ring).
BACK_PROJECTION_STEPS = 1
#: A residual's per-side detail ``δ`` (colour units) within this everywhere is
#: float rounding of ``values + (φ − values) − φ``, and is left out.
DETAIL_TOLERANCE = 2e-5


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
        sides' curve pixels; None where ``δ`` is float rounding (within
        :data:`DETAIL_TOLERANCE`), as for an unedited vectorized portrait.
    relative : bool
        The offsets are relative to the curves' colours (the residual field).
    """

    phi: np.ndarray
    mean: np.ndarray
    boundary: np.ndarray = None
    offset: np.ndarray = None
    detail: tuple = None
    relative: bool = False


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

    def sample(self, image, rows, cols):
        """Bilinear samples (N, C) of ``image`` at the new grid's pixels ``(rows, cols)``."""
        sy, sx = (image.shape[0] / self.shape[0], image.shape[1] / self.shape[1])
        return _bilinear(image, (cols + 0.5) * sx - 0.5, (rows + 0.5) * sy - 0.5)


class Remap:
    """A warp: the new pixel ``(x, y)`` takes the old image at ``(map_x, map_y)``.

    Parameters
    ----------
    map_x, map_y : (H, W) float32
        Source coordinates (pixels of the old grid) of every new pixel, i.e.
        the inverse of the deformation.
    laplacian_factor : float
        What a constant per-pixel Laplacian becomes: ``1/|det J|`` for a map
        with Jacobian ``J`` (1 for a deformation that keeps the scale).
    """

    def __init__(self, map_x, map_y, laplacian_factor=1.0):
        self.map_x = np.ascontiguousarray(map_x, dtype=np.float32)
        self.map_y = np.ascontiguousarray(map_y, dtype=np.float32)
        self.shape = self.map_x.shape
        self._factor = float(laplacian_factor)

    def laplacian_factor(self, source_shape):
        return self._factor

    def _remap(self, image, interpolation):
        return cv2.remap(np.ascontiguousarray(image, dtype=np.float32), self.map_x, self.map_y,
                         interpolation, borderMode=cv2.BORDER_REPLICATE)

    def smooth(self, image):
        return self._remap(image, cv2.INTER_CUBIC)

    def sample(self, image, rows, cols):
        """Bilinear samples (N, C) of ``image`` at the new grid's pixels ``(rows, cols)``."""
        return _bilinear(image, self.map_x[rows, cols], self.map_y[rows, cols])


def _bilinear(image, x, y):
    """Bilinear samples (N, C) of an (H, W, C) image at points, the border replicated."""
    h, w = image.shape[:2]
    x = np.clip(np.asarray(x, np.float64), 0, w - 1)
    y = np.clip(np.asarray(y, np.float64), 0, h - 1)
    x0 = np.minimum(x.astype(np.int64), w - 2) if w > 1 else np.zeros(len(x), np.int64)
    y0 = np.minimum(y.astype(np.int64), h - 2) if h > 1 else np.zeros(len(y), np.int64)
    tx, ty = (x - x0)[:, None], (y - y0)[:, None]
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    top = image[y0, x0] * (1 - tx) + image[y0, x1] * tx
    bottom = image[y1, x0] * (1 - tx) + image[y1, x1] * tx
    return (top * (1 - ty) + bottom * ty).astype(np.float32)


_SOURCES = weakref.WeakKeyDictionary()


def field_sources(pvg, names=None) -> dict:
    """:class:`FieldSource` of each field of ``pvg`` (all, or those in ``names``).

    Cached per PVG until its base or top level changes (the residual's
    offsets are relative to the curves' colours).
    """
    from .io.fieldcodec import potential_of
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
        phi, mean = potential_of(field, lambda f: field_potential(f, dtype=np.float32))
        source = FieldSource(np.ascontiguousarray(phi, dtype=np.float32), np.asarray(mean))
        if field.boundary is not None and name == "fine":
            source.boundary = field.boundary
        elif field.boundary is not None:
            source.relative = True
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
        return np.zeros(3, np.float32), None
    rest = (values + boundary - phi)[mask]
    offset = np.median(rest, axis=0).astype(np.float32)
    rest -= offset
    if np.abs(rest).max() <= DETAIL_TOLERANCE:
        return offset, None
    detail = np.zeros_like(phi)
    detail[mask] = rest
    left, right = (sides & LEFT_SIDE) > 0, (sides & RIGHT_SIDE) > 0
    return offset, (nearest_fill(detail, left if left.any() else mask),
                    nearest_fill(detail, right if right.any() else mask))


def regrid_field(source: FieldSource, grid, base=None, laplacian=True, with_potential=False):
    """One field on the new grid: its Laplacian and curve-pixel offsets.

    Parameters
    ----------
    source : FieldSource
    grid : Resize or Remap
    base : (mask, values, sides), optional
        The new grid's base level (:func:`pvgcl.rasterize.rasterize_base`
        with ``sides=True``); without it no offsets are made.
    laplacian : bool
        Make the Laplacian.
    with_potential : bool
        Also return the resampled potential (when the Laplacian has no
        constant part, it is the new field's :attr:`~pvgcl.model.Field.potential`).

    Returns
    -------
    laplacian : (h, w, 3) float32 or None
        ``Δ(grid(φ)) + mean·factor``.
    boundary : (h, w, 3) float32 or None
        The offsets, meaningful on the new curve pixels (zero off them for
        a residual field; the fine field's offsets cover the whole grid).
    potential : (h, w, 3) float32 or None, only with ``with_potential``
    """
    warped = None
    lap = boundary = None
    if laplacian:
        warped = grid.smooth(source.phi)
        lap = laplacian_host(warped)
        lap += (source.mean * grid.laplacian_factor(source.phi.shape[:2])).astype(np.float32)
    if base is not None and source.boundary is not None:
        # the vectorizer's fine field is its own offsets (φ = I − I_rh): warp it once
        boundary = warped if source.boundary is source.phi and warped is not None \
            else grid.smooth(source.boundary)
    elif base is not None and source.offset is not None:
        if warped is None:
            warped = grid.smooth(source.phi)
        boundary = _relative_boundary(source, grid, warped, *base)
    if with_potential:
        exact = laplacian and not np.any(source.mean)
        return lap, boundary, warped if exact else None
    return lap, boundary


def _relative_boundary(source, grid, warped, mask, values, sides):
    """``grid(φ) + c + δ(side) − values`` on the new curve pixels, zero elsewhere."""
    from .rasterize import LEFT_SIDE, RIGHT_SIDE

    rows, cols = np.nonzero(mask)
    detail = 0.0
    if source.detail is not None:
        left, right = (grid.sample(d, rows, cols) for d in source.detail)
        side = sides[rows, cols]
        has_left, has_right = (side & LEFT_SIDE) > 0, (side & RIGHT_SIDE) > 0
        detail = np.where((has_left & has_right)[:, None], 0.5 * (left + right),
                          np.where(has_right[:, None], right, left))
    boundary = np.zeros(mask.shape + (3,), np.float32)
    boundary[rows, cols] = warped[rows, cols] + source.offset + detail - values[rows, cols]
    return boundary
