"""Probability edges I_e: the colour part of Gb (Leordeanu et al., ECCV 2012).

The paper (§3.2, §4) extracts the geometry of its diffusion curves from the
probability edges of the highlight-compensated retouched image ``I_rh``.  The
colour part of Gb has a closed form (``shared/docs/edges.md``):

- window radius ``w = round(0.016·diagonal)``; on offsets ``p`` of the
  ``(2w+1)²`` window the step profile ``X(p) = p/|p|`` (``p`` itself for
  ``|p| ≤ 1``), weighted by a Gaussian of σ = ``w/(2√2)``, zero beyond ``w``:
  the filters ``G_x`` and ``G_y``;
- layers: each RGB channel min–max normalised, converted to CIE Lab, a and b
  multiplied by 1.9;
- the colour structure tensor ``M = Σ_i J_iᵀ J_i`` of ``J_i = (L_i∗G_x,
  L_i∗G_y)``, strength ``√λ_max`` min–max normalised, orientation from the
  eigenvector;
- non-maximum suppression across the edge (radius 2).

Everything per pixel runs as OpenCL kernels (``kernels/edges.cl``).  Two
choices keep it inside the time budget on a CPU device:

* ``G_x`` is not separable, so it is factored by an SVD into
  :data:`FILTER_RANK` separable terms (L1 error < 2 %); ``G_y = G_xᵀ`` reuses
  the factors.  A 47×47 window then costs 2·3·47 taps per layer instead of
  2·47².
* For large images the tensor is computed on a copy downsampled by an
  integer factor so that the window radius stays ≤ :data:`MAX_WORK_RADIUS`
  (the filter's σ is ≥ 4 px there, so the smooth tensor loses nothing to the
  coarser grid), then upsampled bicubically; eigen-solve and NMS run at full
  resolution so edge positions keep full-pixel accuracy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .._validate import as_real_rgb
from ..channels import channel_range
from ..device import get_context
from ..errors import InputError

#: Window radius as a fraction of the image diagonal (Gb's colour layers).
RADIUS_FRACTION = 0.016
#: Gain on the Lab a and b layers (Gb's colour weighting).
CHROMA_GAIN = 1.9
#: Separable terms of the SVD factorisation of the step filter.
FILTER_RANK = 3
#: Largest window radius computed directly; larger images are downsampled.
MAX_WORK_RADIUS = 8
#: NMS compares with the strength this many pixels either side (doc: 2).
NMS_RADIUS = 2
#: Hysteresis on the normalised NMS strength: keep 8-connected ridges whose
#: pixels are ≥ LOW and which reach HIGH somewhere.
HYSTERESIS_LOW = 0.02
HYSTERESIS_HIGH = 0.06
#: Outputs per work-item along x of the row and column passes and of the NMS
#: on CPU devices (``VX`` of ``kernels/edges.cl``); the GPU code paths take one.
CPU_VECTOR_WIDTH = 16
#: Work-group shape of the per-pixel kernels on CPU devices (PoCL's own choice
#: for a 1024² launch ran ``tensor_eigen`` 2–3× slower); GPUs choose their own.
CPU_LOCAL_SIZE = (8, 4)
#: Kernels that run better with another shape there: ``rank_drop`` stays
#: scalar (its zero shortcut, most of a map) and pays per group launched
#: (7.4 → 2.9 ms on a 1024² DC map, 8 % non-zero).
CPU_LOCAL_SIZES = {"rank_drop": (256, 1)}


@dataclass
class EdgeMap:
    """Probability edges of an image.

    Attributes
    ----------
    strength : (H, W) float32
        Edge strength ``√λ_max`` min–max normalised to [0, 1].
    orientation : (H, W) float32
        Angle θ in radians, [0, π), of the edge *tangent* ``(cos θ, sin θ)``
        in ``(x, y)`` image coordinates (``y`` down); the colour gradient is
        along ``(sin θ, −cos θ)``.
    thin : (H, W) bool
        Edge pixels after non-maximum suppression and hysteresis.
    nms : (H, W) float32
        Normalised strength on the NMS ridges, zero elsewhere.
    radius : int
        Window radius ``w`` in pixels of the input image.
    """

    strength: np.ndarray
    orientation: np.ndarray
    thin: np.ndarray
    nms: np.ndarray
    radius: int

    @property
    def shape(self):
        return self.strength.shape


def window_radius(height: int, width: int) -> int:
    """Gb window radius ``round(0.016·diagonal)`` (≥ 1) for an image size."""
    return max(1, int(round(RADIUS_FRACTION * math.hypot(height, width))))


@lru_cache(maxsize=32)
def step_filters(radius: int) -> np.ndarray:
    """The step filter ``G_x`` of a window radius, ``(2r+1)×(2r+1)`` float64.

    Indexed ``[row, col]`` = offset ``(y, x) = (row − r, col − r)``;
    ``G_y`` is its transpose.  Normalised so that ``Σ|G_x| = 1`` (the doc's
    ``Σ|X_x|`` normalisation up to a constant, which the min–max
    normalisation of the strength removes anyway).
    """
    sigma = radius / (2.0 * math.sqrt(2.0))
    y, x = np.mgrid[-radius:radius + 1, -radius:radius + 1].astype(np.float64)
    r = np.hypot(x, y)
    profile = np.where(r > 1.0, x / np.maximum(r, 1e-12), x)
    g = profile * np.exp(-r ** 2 / (2.0 * sigma ** 2)) * (r <= radius)
    return g / np.abs(g).sum()


@lru_cache(maxsize=32)
def _factors(radius: int):
    """Row and column factors (each ``2·RANK × taps`` float32) of G_x, G_y."""
    g = step_filters(radius)
    u, s, vt = np.linalg.svd(g)
    rank = min(FILTER_RANK, len(s))
    uk = u[:, :rank] * s[:rank]           # y-factors of G_x (singular value folded in)
    vk = vt[:rank]                        # x-factors of G_x
    pad = FILTER_RANK - rank              # tiny windows: pad with zero terms
    zeros = np.zeros((pad, g.shape[0]))
    row = np.vstack([vk, zeros, u[:, :rank].T, zeros])          # x-factors: G_x then G_y
    col = np.vstack([uk.T, zeros, (vk * s[:rank, None]), zeros])  # y-factors: G_x then G_y
    return (np.ascontiguousarray(row, dtype=np.float32),
            np.ascontiguousarray(col, dtype=np.float32))


def vector_width(ctx) -> int:
    """Outputs per work-item along x of the row kernels (``VX``) on a context."""
    return 1 if ctx.gpu_code_paths else CPU_VECTOR_WIDTH


def kernel_options(ctx) -> tuple:
    """Build options of ``kernels/edges.cl`` on a context (shared by every
    kernel of the file, so that it is built once)."""
    return (f"-DRANK={FILTER_RANK}", f"-DVX={vector_width(ctx)}", f"-DNMS_RADIUS={NMS_RADIUS}")


def launch_per_pixel(ctx, name: str, width: int, height: int, *args) -> None:
    """Run the ``edges.cl`` kernel ``name`` on one work-item per pixel of a
    ``width × height`` grid (its own bounds checks drop the padding items)."""
    local = None
    size = (width, height)
    if not ctx.gpu_code_paths:
        local = CPU_LOCAL_SIZES.get(name, CPU_LOCAL_SIZE)
        size = tuple(-(-n // m) * m for n, m in zip(size, local))
    ctx.kernel("edges", name, kernel_options(ctx))(ctx.queue, size, local, *args)


def _work_factor(height: int, width: int) -> int:
    return max(1, math.ceil(window_radius(height, width) / MAX_WORK_RADIUS))


def structure_tensor(image, ctx=None) -> np.ndarray:
    """Gb colour structure tensor of an image at its own resolution.

    Parameters
    ----------
    image : (H, W, 3) float array, RGB in [0, 1]

    Returns
    -------
    (3, H, W) float32
        Planes ``a = Σ J_x²``, ``b = Σ J_x·J_y``, ``d = Σ J_y²``.
    """
    img = as_real_rgb(image)
    ctx = get_context(ctx)
    h, w = img.shape[:2]
    radius = window_radius(h, w)
    lo, hi = channel_range(img)
    # A constant channel carries no edge; scale 0 maps it to a constant layer.
    scale = np.where(hi - lo > 1e-6, 1.0 / np.maximum(hi - lo, 1e-6), 0.0)
    opts = kernel_options(ctx)
    vx = vector_width(ctx)
    row_f, col_f = (ctx.to_device(f) for f in _factors(radius))
    src = ctx.to_device(img)
    pw, ph = w + 2 * radius, h + 2 * radius
    layers = ctx.empty((3, ph, pw), np.float32)
    ctx.kernel("edges", "lab_layers", opts)(
        ctx.queue, (-(-pw // vx), ph), None, src.data, layers.data, np.int32(w), np.int32(h),
        np.int32(radius), *(np.float32(v) for v in lo), *(np.float32(v) for v in scale),
        np.float32(CHROMA_GAIN))
    rows = ctx.empty((3, 2 * FILTER_RANK, ph, w), np.float32)
    ctx.kernel("edges", "step_rows", opts)(
        ctx.queue, (-(-w // vx), ph, 3), None, layers.data, row_f.data, rows.data,
        np.int32(w), np.int32(h), np.int32(radius))
    tensor = ctx.empty((3, h, w), np.float32)
    ctx.kernel("edges", "step_tensor", opts)(
        ctx.queue, (-(-w // vx), h), None, rows.data, col_f.data, tensor.data,
        np.int32(w), np.int32(h), np.int32(3), np.int32(radius))
    return tensor.get()


def probability_edges(image, ctx=None, *, low: float = HYSTERESIS_LOW,
                      high: float = HYSTERESIS_HIGH) -> EdgeMap:
    """Probability edges ``I_e`` of an RGB image (Gb, colour layers).

    Parameters
    ----------
    image : (H, W, 3) float array
        RGB in [0, 1]; the paper uses ``I_rh``.
    ctx : None, str or DeviceContext, optional
        OpenCL device (see :func:`pvgcl.device.get_context`).
    low, high : float
        Hysteresis thresholds on the normalised NMS strength.

    Returns
    -------
    EdgeMap

    Raises
    ------
    InputError
        For an image that is not H×W×3 finite real values.
    """
    img = as_real_rgb(image)
    if not 0.0 <= low <= high <= 1.0:
        raise InputError(f"hysteresis thresholds need 0 ≤ low ≤ high ≤ 1, got {low}, {high}")
    ctx = get_context(ctx)
    h, w = img.shape[:2]
    factor = _work_factor(h, w)
    if factor > 1:
        small = cv2.resize(img, (max(2, round(w / factor)), max(2, round(h / factor))),
                           interpolation=cv2.INTER_AREA)
        coarse = structure_tensor(small, ctx)
        tensor = np.empty((len(coarse), h, w), np.float32)   # each plane resized in place
        for plane, out in zip(coarse, tensor):
            cv2.resize(plane, (w, h), dst=out, interpolation=cv2.INTER_CUBIC)
    else:
        tensor = structure_tensor(img, ctx)
    t_dev = ctx.to_device(np.ascontiguousarray(tensor, dtype=np.float32))
    strength = ctx.empty((h, w), np.float32)
    orientation = ctx.empty((h, w), np.float32)
    normal = ctx.empty((2, h, w), np.float32)
    launch_per_pixel(ctx, "tensor_eigen", w, h, t_dev.data, strength.data, orientation.data,
                     normal.data, np.int32(w), np.int32(h))
    s = strength.get()
    lo, hi = float(s.min()), float(s.max())
    span = hi - lo
    if span <= 0:
        zeros = np.zeros((h, w), np.float32)
        return EdgeMap(zeros, orientation.get(), np.zeros((h, w), bool), zeros.copy(),
                       window_radius(h, w))
    # The kernel normalises too, in float32 as numpy's (s - lo) / span would.
    ridge = ctx.empty((h, w), np.float32)
    unit = ctx.empty((h, w), np.float32)
    ctx.kernel("edges", "edge_nms", kernel_options(ctx))(
        ctx.queue, (-(-w // vector_width(ctx)), h), None, strength.data, normal.data,
        ridge.data, unit.data, np.int32(w), np.int32(h), np.float32(lo + low * span),
        np.float32(lo), np.float32(span))
    nms = ridge.get()
    return EdgeMap(unit.get(), orientation.get(), hysteresis(nms, low, high), nms,
                   window_radius(h, w))


def hysteresis(ridge: np.ndarray, low: float, high: float) -> np.ndarray:
    """8-connected components of ``ridge ≥ low`` that reach ``high``.

    Parameters
    ----------
    ridge : (H, W) float array
    low, high : float

    Returns
    -------
    (H, W) bool
    """
    weak = ridge >= low
    if low >= high:
        return weak
    n, labels = cv2.connectedComponents(weak.view(np.uint8), connectivity=8)
    # Look-ups only at the weak pixels (a few % of a portrait's; the others
    # are label 0, not strong): the strong ones are among them (high > low).
    at = np.flatnonzero(weak)
    label = labels.ravel()[at]
    strong = np.zeros(n, dtype=bool)
    strong[label[ridge.ravel()[at] >= high]] = True
    out = np.zeros(weak.shape, dtype=bool)
    out.ravel()[at] = strong[label]
    return out
