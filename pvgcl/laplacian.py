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
