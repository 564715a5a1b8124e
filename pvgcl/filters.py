"""Image filters that run as OpenCL kernels.

:func:`median_filter` softens the boundaries of the highlight and shadow
images before their Poisson regions are traced (paper, Section 5.1) and
serves the retouching stage's blemish detector.
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from .device import get_context
from .errors import InputError

#: Largest supported median radius: the (2r+1)² window lives in private
#: memory, 441 floats at r = 10, which every OpenCL device can hold.
MAX_MEDIAN_RADIUS = 10
#: Largest radius served on CPU devices by the branch-free sorting-network
#: kernel (``median_filter_network`` in ``kernels/median.cl``): its
#: straight-line code, and PoCL's first (uncached) build of it (~5 s at
#: r = 5), grow about as r⁴, while its lead over the selection kernel shrinks.
MAX_NETWORK_RADIUS = 5
#: Work-group shape (x, y); 64 items fit every device's limit.
_LOCAL = (16, 4, 1)


def disk(radius: float) -> np.ndarray:
    """Disc structuring element of radius ``round(radius)`` (at least 1) px:
    ``(2r+1)×(2r+1)`` uint8, OpenCV's ``MORPH_ELLIPSE``."""
    import cv2
    r = max(1, int(round(radius)))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _round_up(value: int, multiple: int) -> int:
    return (value + multiple - 1) // multiple * multiple


def median_filter(image, radius: int, ctx=None) -> np.ndarray:
    """Median over a ``(2r+1)×(2r+1)`` square window, per channel.

    Borders are clamped to the edge (the same result as
    ``scipy.ndimage.median_filter(image, size=(2r+1, 2r+1[, 1]),
    mode="nearest")``, bit for bit).

    Parameters
    ----------
    image : numpy.ndarray
        ``H×W`` or ``H×W×C`` real array (any size ≥ 1×1); computed in float32.
    radius : int
        Window radius ``r`` in pixels, 0 … :data:`MAX_MEDIAN_RADIUS`
        (0 returns a float32 copy).
    ctx : None, str or DeviceContext, optional
        OpenCL device (see :func:`pvgcl.device.get_context`).

    Returns
    -------
    numpy.ndarray
        float32 array of the input's shape.

    Raises
    ------
    InputError
        For a non-real or non-finite array, a wrong number of dimensions, or
        a radius that is not an integer in range.
    """
    if isinstance(radius, bool) or not isinstance(radius, (int, np.integer)):
        raise InputError(f"median radius must be an integer, not {radius!r}")
    radius = int(radius)
    if not 0 <= radius <= MAX_MEDIAN_RADIUS:
        raise InputError(f"median radius must be in 0…{MAX_MEDIAN_RADIUS}, not {radius}")
    arr = np.asarray(image)
    if arr.dtype.kind not in ("f", "u", "i") or arr.ndim not in (2, 3) or arr.size == 0:
        raise InputError(f"median_filter needs a non-empty H×W or H×W×C real array, got "
                         f"shape {arr.shape} dtype {arr.dtype}")
    data = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.isfinite(data).all():
        raise InputError("median_filter input contains NaN or infinite values")
    if radius == 0:
        return data.copy()
    height, width = data.shape[:2]
    channels = data.shape[2] if data.ndim == 3 else 1

    ctx = get_context(ctx)
    # GPUs keep Wirth's selection kernel, unchanged.  On CPUs (PoCL) its
    # data-dependent branches defeat the vectoriser; the sorting-network
    # kernel is branch-free: ~6-16× faster for r <= 3, ~3.6× at r = 5.
    # Both return an element of the window, so the results are identical.
    name = ("median_filter_network"
            if not ctx.gpu_code_paths and radius <= MAX_NETWORK_RADIUS else "median_filter")
    # A fresh Kernel object per call: cheap, and safe if threads share the context.
    kernel = cl.Kernel(ctx.program("median", (f"-DRADIUS={radius}",)), name)
    src = ctx.to_device(data)
    dst = ctx.empty(data.shape, np.float32)
    global_size = (_round_up(width, _LOCAL[0]), _round_up(height, _LOCAL[1]), channels)
    kernel(ctx.queue, global_size, _LOCAL, src.data, dst.data,
           np.int32(width), np.int32(height), np.int32(channels))
    return dst.get()
