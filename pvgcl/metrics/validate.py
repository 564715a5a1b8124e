"""Input checks shared by all metrics.

Every metric takes H×W×3 RGB images, either ``uint8`` (0–255) or floating
point in [0, 1] (sRGB-encoded, as read from a PNG/JPEG), and turns them into
contiguous ``float32`` arrays here.  Anything else raises
:class:`pvgcl.errors.InputError` with a message that names the argument and
the problem; the messages are part of the tested interface.
"""
from __future__ import annotations

import numbers

import numpy as np

from ..errors import InputError

__all__ = ["as_rgb", "as_pair", "as_mask", "as_ppd"]


def _shape_text(shape) -> str:
    return "×".join(str(int(s)) for s in shape)


def as_rgb(image, name: str = "image") -> np.ndarray:
    """Check one image and return it as a contiguous H×W×3 ``float32`` array.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        ``uint8`` (divided by 255) or floating point with values in [0, 1].
    name : str
        How the argument is called in error messages.

    Returns
    -------
    ndarray, shape (H, W, 3), float32, C-contiguous

    Raises
    ------
    InputError
        For a non-array, a wrong dtype, a wrong shape (single channel,
        H×W×1, channels-first, alpha), an empty image, NaN/inf, or float
        values outside [0, 1].
    """
    if isinstance(image, (str, bytes)) or image is None:
        raise InputError(f"{name} must be an H×W×3 array, got {type(image).__name__}")
    try:
        array = np.asarray(image)
    except Exception:  # ragged lists and the like
        raise InputError(f"{name} must be an H×W×3 array, got {type(image).__name__}") from None
    dtype = array.dtype
    if dtype == np.bool_ or not (dtype == np.uint8 or np.issubdtype(dtype, np.floating)):
        raise InputError(f"{name} has dtype {dtype}; expected uint8 (0–255) "
                         "or float in [0, 1]")
    shape = array.shape
    if array.ndim == 2:
        raise InputError(f"{name} is a single-channel {_shape_text(shape)} image; "
                         "expected H×W×3 RGB")
    if array.ndim != 3:
        raise InputError(f"{name} has shape {shape}; expected H×W×3 RGB")
    if shape[2] != 3:
        if shape[0] == 3 and shape[2] > 4:
            raise InputError(f"{name} has shape {_shape_text(shape)}, which looks channels-first "
                             "(3×H×W); expected H×W×3 — use np.moveaxis(image, 0, -1)")
        if shape[2] == 1:
            raise InputError(f"{name} has a single channel ({_shape_text(shape)}); "
                             "expected H×W×3 RGB")
        if shape[2] == 4:
            raise InputError(f"{name} has 4 channels ({_shape_text(shape)}); expected H×W×3 RGB "
                             "— drop or composite the alpha channel first")
        raise InputError(f"{name} has {shape[2]} channels ({_shape_text(shape)}); "
                         "expected H×W×3 RGB")
    if shape[0] == 0 or shape[1] == 0:
        raise InputError(f"{name} is empty ({_shape_text(shape)})")
    if dtype == np.uint8:
        return np.ascontiguousarray(array, dtype=np.float32) / np.float32(255.0)
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} contains NaN or infinite values")
    lo, hi = float(array.min()), float(array.max())
    if lo < 0.0 or hi > 1.0:
        raise InputError(f"{name} has values outside [0, 1] (min {lo:.6g}, max {hi:.6g}); "
                         "float images must be sRGB in [0, 1]")
    return np.ascontiguousarray(array, dtype=np.float32)


def as_pair(a, b, names=("reference", "test")):
    """Check two images with :func:`as_rgb` and that their sizes agree.

    Returns
    -------
    (ndarray, ndarray)
        Both H×W×3 ``float32``.
    """
    a = as_rgb(a, names[0])
    b = as_rgb(b, names[1])
    if a.shape != b.shape:
        raise InputError(f"{names[0]} is {_shape_text(a.shape[:2])} but {names[1]} is "
                         f"{_shape_text(b.shape[:2])} (H×W); the images must have the same size")
    return a, b


def as_mask(mask, shape, name: str = "mask"):
    """Check an optional region mask for images of ``shape`` (H, W, ...).

    Parameters
    ----------
    mask : None or array_like, shape (H, W)
        Boolean (or 0/1 numbers); True marks the pixels the mean covers.

    Returns
    -------
    None or ndarray, shape (H, W), bool, C-contiguous

    Raises
    ------
    InputError
        If the mask has another size, non-finite values, or selects nothing.
    """
    if mask is None:
        return None
    array = np.asarray(mask)
    if array.dtype != np.bool_ and not np.issubdtype(array.dtype, np.number):
        raise InputError(f"{name} has dtype {array.dtype}; expected bool")
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if array.shape != tuple(shape[:2]):
        raise InputError(f"{name} has shape {_shape_text(array.shape)} but the images are "
                         f"{_shape_text(shape[:2])} (H×W)")
    if array.dtype != np.bool_:
        if not np.all(np.isfinite(array)):
            raise InputError(f"{name} contains NaN or infinite values")
        array = array != 0
    if not array.any():
        raise InputError(f"{name} selects no pixels")
    return np.ascontiguousarray(array)


def as_ppd(ppd) -> float:
    """Check a pixels-per-degree value: a finite number > 0."""
    if isinstance(ppd, bool) or not isinstance(ppd, numbers.Real):
        raise InputError(f"ppd must be a number, got {type(ppd).__name__}")
    value = float(ppd)
    if not np.isfinite(value) or value <= 0.0:
        raise InputError(f"ppd must be a finite number > 0, got {value:g}")
    return value
