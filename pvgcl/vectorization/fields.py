"""Stage 6: the top-level fields, fine details (fPR) and residuals (rPR).

The paper (§5.2) defines ``rPR = ΔI_rh`` and ``fPR = ΔI − rPR`` with Δ the
renderer's 5-point Neumann operator (:func:`pvgcl.laplacian.laplacian_host`;
the OpenCL kernel :func:`pvgcl.laplacian.laplacian` computes the same).  Those
Laplacians fix every pixel *off* the diffusion curves; the
curve pixels are Dirichlet with the curves' smooth boundary colours
``values``, which differ from the photo there.  So each field also carries
colour offsets for the curve pixels (:attr:`pvgcl.model.Field.boundary`)::

    residual.laplacian = Δ I_rh         residual.boundary = I_rh − values  (on curve pixels)
    fine.laplacian     = Δ I − Δ I_rh   fine.boundary     = I − I_rh

Then DC + rPR solves ``Δu = ΔI_rh`` with ``u = I_rh`` on the curves, whose
unique solution is ``I_rh`` (the retouched portrait with its light), and
base + top renders ``I`` exactly, curve pixels included, up to the solver's
tolerance and the file's quantization.

``I_rh − values`` is only meaningful on the curve pixels; it is extended to
the whole grid with the value of the nearest curve pixel so that it survives
resampling (renders at ``scale ≠ 1``) and small curve moves.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..laplacian import laplacian_host
from ..primitive import freeze
from ..strips import STRIP_ROWS


@dataclass
class TopFields:
    """The two top-level fields of a portrait, H×W×3 float32 each."""

    fine: np.ndarray
    fine_boundary: np.ndarray
    residual: np.ndarray
    residual_boundary: np.ndarray
    image_rh: np.ndarray = None

    def add_to(self, pvg):
        """Set them as the PVG's ``"fine"`` and ``"residual"`` fields.

        Each field keeps the image it is the Laplacian of (``I − I_rh`` and
        ``I_rh``) as its potential, so that the ``.pvg`` stores those images.
        The four arrays of this object become read-only: the fields share them.
        """
        freeze(self.fine, self.fine_boundary, self.residual, self.residual_boundary)
        pvg.set_field("fine", self.fine, boundary=self.fine_boundary,
                      potential=self.fine_boundary)
        pvg.set_field("residual", self.residual, boundary=self.residual_boundary,
                      potential=self.image_rh)


def nearest_fill(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Extend ``values`` from the ``mask`` pixels to every pixel (nearest mask pixel).

    Parameters
    ----------
    values : (H, W, C) array, meaningful on ``mask``
    mask : (H, W) bool

    Returns
    -------
    (H, W, C) float32; zeros if the mask is empty.
    """
    values = np.asarray(values, dtype=np.float32)
    if not mask.any():
        return np.zeros_like(values)
    seeds, nearest = _nearest_table(np.asarray(mask, dtype=bool))
    # gather the K seeds' values first, then index that small table (half the
    # time of one big gather); (H, W) indices give the (H, W, C) result
    # directly, an array that owns its memory (a Field keeps it without a copy)
    return np.take(_gather(values, seeds), nearest, axis=0)


def mask_values(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The ``mask`` pixels' values in raster order, ``(K, 1, C)`` float32
    (``values[mask]``, from the indices :func:`nearest_fill` keeps)."""
    values = np.asarray(values, dtype=np.float32)
    seeds, _ = _nearest_table(np.asarray(mask, dtype=bool))
    return _gather(values, seeds)[:, None, :]


def _gather(values: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """``(K, C)``: the pixels ``seeds`` (flat indices) of an H×W×C image, by
    ``np.take`` (a quarter of the time of the same fancy indexing)."""
    return np.take(values.reshape(-1, values.shape[2]), seeds, axis=0)


def nearest_fill_error(values: np.ndarray, mask: np.ndarray, target: np.ndarray) -> float:
    """``cv2.norm(nearest_fill(values, mask), target, cv2.NORM_INF)``, the same number.

    ``values`` are the ``mask`` pixels' own, ``(K, 1, C)`` in raster order
    (:func:`mask_values`).  The fill is gathered and compared a strip of rows
    at a time, so the H×W×C fill is never written out (a maximum is exact in
    any order).
    """
    target = np.asarray(target, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return cv2.norm(target, cv2.NORM_INF)
    seeds, nearest = _nearest_table(mask)
    table = np.asarray(values, dtype=np.float32).reshape(len(seeds), target.shape[2])
    return max(cv2.norm(np.take(table, nearest[top:top + STRIP_ROWS], axis=0),
                        target[top:top + STRIP_ROWS], cv2.NORM_INF)
               for top in range(0, target.shape[0], STRIP_ROWS))


#: ``"last"``: ``(mask, seeds, nearest)`` of the last :func:`nearest_fill`
#: (replaced whole, so threads may share it).
_LAST_TABLE: dict = {}


def _nearest_table(mask: np.ndarray):
    """``(seeds, nearest)``: the flat indices of the ``mask`` pixels and, per
    pixel, the number of its nearest one among them.  The last table is kept:
    the fields stage, ``pvgcl.save`` and ``pvgcl.load`` fill from the same
    curve pixels, and comparing masks costs a fraction of a distance transform."""
    last = _LAST_TABLE.get("last")
    if last is not None and last[0].shape == mask.shape and np.array_equal(last[0], mask):
        return last[1], last[2]
    # distanceTransformWithLabels measures the distance to zero pixels and
    # labels each pixel with its nearest zero pixel (1..K in raster order):
    # make the mask the zeros.
    _, labels = cv2.distanceTransformWithLabels((~mask).astype(np.uint8), cv2.DIST_L2,
                                                cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL)
    labels -= 1
    seeds = np.flatnonzero(mask.ravel())
    _LAST_TABLE["last"] = (mask.copy(), seeds, labels)
    return seeds, labels


def top_fields(image, image_rh, mask, values) -> TopFields:
    """Fine-detail and residual fields of a portrait.

    Parameters
    ----------
    image : (H, W, 3) float array
        The input ``I`` in [0, 1].
    image_rh : (H, W, 3) float array
        The highlight-compensated retouched image ``I_rh``.
    mask : (H, W) bool
        Diffusion-curve (Dirichlet) pixels, from
        :func:`pvgcl.rasterize.rasterize_base`.
    values : (H, W, 3) float array
        Their rasterized colours.

    Returns
    -------
    TopFields
        Laplacians in the renderer's convention (``Σ neighbours − deg·u``)
        and the colour offsets on the curve pixels.
    """
    image = np.asarray(image, dtype=np.float32)
    image_rh = np.asarray(image_rh, dtype=np.float32)
    if image.ndim != 3 or image.shape[2] != 3 or image_rh.shape != image.shape:
        raise InputError(f"image {image.shape} and image_rh {image_rh.shape} must be the "
                         "same H×W×3 shape")
    m = np.asarray(mask, dtype=bool)
    if m.shape != image.shape[:2] or np.shape(values) != image.shape:
        raise InputError(f"mask {m.shape} and values {np.shape(values)} must match the "
                         f"image {image.shape}")
    # The stencil on the host: these images are host arrays, and the round trip
    # of six planes to the device and back costs several times the 5-point
    # stencil itself (bench/dataset.py, CPU per image).
    residual = laplacian_host(image_rh)
    fine = cv2.subtract(laplacian_host(image), residual)
    return TopFields(fine=fine, fine_boundary=cv2.subtract(image, image_rh), residual=residual,
                     residual_boundary=nearest_fill(
                         cv2.subtract(image_rh, np.asarray(values, np.float32)), m),
                     image_rh=image_rh)
