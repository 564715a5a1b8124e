"""The 5-point Laplacian with a Neumann border — the renderer's operator.

``laplacian(u)[y, x] = Σ inside neighbours − deg·u[y, x]`` where ``deg`` counts
the neighbours inside the image.  The vectorizer uses it for the top-level
fields (fPR, rPR), so base + top reproduces an image exactly.
"""
from __future__ import annotations

import numpy as np

from .device import get_context


def laplacian_numpy(u: np.ndarray) -> np.ndarray:
    """Reference implementation on the host.

    Parameters
    ----------
    u : (H, W) or (H, W, C) array

    Returns
    -------
    ndarray, same shape, float64 for float64 input else float32
    """
    u = np.asarray(u)
    dtype = np.float64 if u.dtype == np.float64 else np.float32
    u = u.astype(dtype, copy=False)
    lap = np.zeros_like(u)
    # each interior edge couples two pixels: add the difference to both ends
    dx = u[:, 1:] - u[:, :-1]
    lap[:, :-1] += dx
    lap[:, 1:] -= dx
    dy = u[1:] - u[:-1]
    lap[:-1] += dy
    lap[1:] -= dy
    return lap


_STENCIL = np.array([[0, 1, 0], [1, -4, 1], [0, 1, 0]], dtype=np.float64)


def laplacian_host(u: np.ndarray) -> np.ndarray:
    """The same operator on the host with OpenCV (a 3×3 filter, replicated border).

    Replicating the border makes each outside neighbour equal to the pixel
    itself, which drops it from the stencil: the Neumann convention.  For
    images already on the host this is cheaper than a round trip to the
    device (the stencil does 5 operations per pixel; a transfer costs more).

    Parameters
    ----------
    u : (H, W) or (H, W, C) float32 or float64 array, C ≤ 4 per call

    Returns
    -------
    ndarray of ``u``'s shape and float dtype
    """
    import cv2
    u = np.asarray(u)
    if u.dtype not in (np.float32, np.float64):
        u = u.astype(np.float32)
    return cv2.filter2D(u, -1, _STENCIL.astype(u.dtype), borderType=cv2.BORDER_REPLICATE)


def laplacian(u: np.ndarray, ctx=None) -> np.ndarray:
    """5-point Neumann Laplacian of an H×W×C image, computed by OpenCL.

    Parameters
    ----------
    u : (H, W) or (H, W, C) float array
    ctx : device specification or DeviceContext, optional

    Returns
    -------
    (H, W) or (H, W, C) float32
    """
    ctx = get_context(ctx)
    u = np.asarray(u, dtype=np.float32)
    squeeze = u.ndim == 2
    if squeeze:
        u = u[..., None]
    h, w, c = u.shape
    src = ctx.to_device(u)
    out = ctx.empty((h, w, c), np.float32)
    ctx.kernel("laplacian", "laplacian5")(ctx.queue, (w * c, h), None, src.data, out.data,
                                           np.int32(w), np.int32(h), np.int32(c))
    result = out.get()
    return result[..., 0] if squeeze else result
