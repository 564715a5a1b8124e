"""Checks of arrays, images, masks, colours and numbers: the one place for them.

Every public entry of pvgcl (the model's constructors and edits, the
renderer, the metrics, the vectorizer, the file readers, the CLI) validates
its arguments through these functions, so that bad input of any kind —
a string where a number belongs, ``1e308``, ``inf``, a ragged list, a CHW
array — ends in one :class:`~pvgcl.errors.InputError` whose message names the
argument and the problem, never in an ``OverflowError``, a ``MemoryError`` or
a NumPy warning deep inside.

The documented limits (README, "Limits") are named here once.
"""
from __future__ import annotations

import math
import numbers
import os
import re

import numpy as np

from .errors import InputError

#: Largest grid side, and pixel count, of a PVG, an image or a render.
MAX_SIDE = 16384
MAX_PIXELS = 64 * 1024 * 1024
#: Smallest width or height of an input image, in pixels.
MIN_SIDE = 16
#: Largest absolute point coordinate of a curve or region, in PVG pixels
#: (2²⁰: 64 times the largest grid side).
MAX_COORDINATE = float(2 ** 20)
#: Largest absolute integral Laplacian P of a region, per channel.  P sums a
#: region's per-pixel Laplacian (at most 4 per pixel for colours in [0, 1])
#: over at most MAX_PIXELS pixels, so 2³⁰ is generous for any real edit.
MAX_REGION_LAPLACIAN = float(2 ** 30)
#: Largest absolute field coefficient, and field value (Laplacian or colour offset).
MAX_COEFFICIENT = 1e6
MAX_FIELD_VALUE = 1e6
#: Primitive counts a PVG may hold (a vectorized 1024² portrait has ~300
#: curves of ~20 vertices and ≤ 10 regions).
MAX_CURVES = 100_000
MAX_REGIONS = 10_000
MAX_VERTICES = 4_000_000
#: Memory a render or a vectorization may plan to use unless the
#: environment variable ``PVGCL_MAX_MEMORY`` (bytes, or with a K/M/G suffix)
#: says otherwise.
#: Most solver iterations a render may ask for.
MAX_ITERATIONS = 10_000
#: FLIP's pixels per degree: below 2 its feature filters underflow to NaN,
#: above 1000 its filters span over 270 px (their size grows with ppd).
MIN_PPD, MAX_PPD = 2.0, 1000.0
DEFAULT_MAX_MEMORY = 2 * 1024 ** 3
MEMORY_ENV = "PVGCL_MAX_MEMORY"
#: Planned peak memory of a job: a fixed part plus bytes per pixel, measured
#: as the process's peak RSS at 1024² and 2048² (render 200–280 B/px,
#: vectorize 230–250 B/px; the base rasterization 20–23 B/px traced), with headroom.
JOB_BASE_BYTES = 256 * 1024 ** 2
RENDER_BYTES_PER_PIXEL = 320
VECTORIZE_BYTES_PER_PIXEL = 320
RASTERIZE_BYTES_PER_PIXEL = 24


def _shape_text(shape) -> str:
    return "×".join(str(int(s)) for s in shape)


# ------------------------------------------------------------------ numbers
def as_number(value, name: str, low=-math.inf, high=math.inf, *, low_open=False,
              integer=False) -> float:
    """A real number (not a bool, a string or NaN) within ``[low, high]``.

    Parameters
    ----------
    value : int, float or numpy scalar
    name : str
        How the argument is called in the message.
    low, high : float
        Bounds, inclusive (``low_open=True`` makes ``low`` exclusive).
    integer : bool
        Require an integral value and return an ``int``.

    Raises
    ------
    InputError
        If ``value`` is not a finite real number in range.
    """
    wanted = _number_text(low, high, low_open, integer)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be {wanted}, got {type(value).__name__} {_short(value)}")
    try:
        number = float(value)
    except OverflowError:            # an int of more digits than a float holds
        raise InputError(f"{name} must be {wanted}, got {_short(value)}") from None
    too_low = number <= low if low_open else number < low
    if not math.isfinite(number) or too_low or number > high or (
            integer and not number.is_integer()):
        within = wanted[len("a number "):] if (
            math.isfinite(number) and wanted.startswith("a number in ")) else wanted
        raise InputError(f"{name} must be {within}, got {number:g}")
    return int(value) if integer else number


def _number_text(low, high, low_open, integer) -> str:
    kind = "an integer" if integer else "a number"
    if low == 0 and low_open and high == math.inf:
        return f"a positive {kind[3 if integer else 2:]}"
    if low == -math.inf and high == math.inf:
        return f"a finite {kind[3 if integer else 2:]}"
    return f"{kind} in {'(' if low_open else '['}{low:g}, {high:g}]"


def _short(value, limit: int = 40) -> str:
    try:
        text = repr(value)
    except Exception:        # noqa: BLE001 - any repr failure (e.g. int too long)
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit] + "…"


def check_size(width, height):
    """Validate a grid size; returns ``(width, height)`` as ints.

    Raises
    ------
    InputError
        Unless both are integers ≥ 1 (not bools), each at most
        :data:`MAX_SIDE` and together at most :data:`MAX_PIXELS` pixels.
    """
    for value in (width, height):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or (
                isinstance(value, float) and not (math.isfinite(value) and value.is_integer())):
            raise InputError(f"width and height must be integers, got {_short(width)}×"
                             f"{_short(height)}")
    w, h = int(width), int(height)
    if w != width or h != height:
        raise InputError(f"width and height must be integers, got {_short(width)}×{_short(height)}")
    if w < 1 or h < 1:
        raise InputError(f"width and height must be positive, got {w}×{h}")
    if w > MAX_SIDE or h > MAX_SIDE or w * h > MAX_PIXELS:
        raise InputError(f"size {_short(w)}×{_short(h)} exceeds the limit ({MAX_SIDE} px a "
                         f"side, {MAX_PIXELS} pixels in all)")
    return w, h


def check_image_size(height: int, width: int, what: str, max_pixels: int = MAX_PIXELS) -> None:
    """Refuse an input image (``what`` names it) that is empty, under
    :data:`MIN_SIDE` or over :data:`MAX_SIDE` a side, or over ``max_pixels``."""
    if height == 0 or width == 0:
        raise InputError(f"{what} is empty ({width}×{height} pixels)")
    if height < MIN_SIDE or width < MIN_SIDE:
        raise InputError(f"{what} is {width}×{height} pixels; both sides must be at least "
                         f"{MIN_SIDE} pixels")
    if height > MAX_SIDE or width > MAX_SIDE:
        raise InputError(f"{what} is {width}×{height} pixels; neither side may exceed "
                         f"{MAX_SIDE} pixels")
    if height * width > max_pixels:
        raise InputError(f"{what} is {width}×{height} = {height * width} pixels; the limit is "
                         f"{max_pixels} pixels (pvgcl.io.images.MAX_PIXELS)")


# ------------------------------------------------------------------ arrays
def as_float_array(values, name: str, what: str, limit: float | None = None,
                   unit: str = "values") -> np.ndarray:
    """``values`` as a float64 array, finite and (with ``limit``) within ±limit.

    ``what`` describes the expected form for the message ("an N×2 array of
    (x, y) pixel coordinates")."""
    array = _float64(values, name, what)
    if limit is None:
        _check_finite(array, name, unit)
        return array
    # one reduction: the largest magnitude is NaN or inf where a value is, and
    # fails the bound then too (checked first below, for its own message)
    largest = float(np.abs(array).max(initial=0.0))
    if not largest <= limit:
        _check_finite(array, name, unit)
        raise InputError(f"{name} must lie within ±{limit:g}, got {largest:g}")
    return array


def _float64(values, name: str, what: str) -> np.ndarray:
    """``values`` as a float64 array, or the InputError saying they are not numbers."""
    try:
        return np.asarray(values, dtype=np.float64)
    except OverflowError:
        raise InputError(f"{name} hold a number too large for a float") from None
    except (TypeError, ValueError):
        raise InputError(f"{name} must be {what}") from None


def _check_finite(array: np.ndarray, name: str, unit: str = "values") -> None:
    if not np.isfinite(array).all():
        raise InputError(f"{name} contain NaN or infinite {unit}")


def as_points(points, name: str = "points") -> np.ndarray:
    """An N×2 float64 array of finite ``(x, y)`` within ±:data:`MAX_COORDINATE`."""
    what = "an N×2 array of (x, y) pixel coordinates"
    pts = as_float_array(points, name, what, MAX_COORDINATE, unit="coordinates")
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{name} must be {what}, got shape {pts.shape}")
    return pts


def as_colors(colors, n: int, name: str) -> np.ndarray:
    """One RGB in [0, 1], or ``n`` of them, as an (n, 3) float64 array."""
    what = "one RGB colour or one RGB colour per vertex"
    c = _float64(colors, name, what)
    if c.shape == (3,):
        c = np.broadcast_to(c, (n, 3))
    if c.shape != (n, 3):
        _check_finite(c, name)                 # a NaN is reported before the shape
        raise InputError(f"{name} must be one RGB colour or one per vertex ({n}×3), got shape {c.shape}")
    # NaN propagates through min and max and fails both comparisons: the
    # range test is the finiteness test too (checked first, for its message)
    low, high = c.min(initial=0.0), c.max(initial=0.0)
    if not (low >= 0.0 and high <= 1.0):
        _check_finite(c, name)
        raise InputError(f"{name} must be float RGB in [0, 1], got values in "
                         f"[{c.min():.4g}, {c.max():.4g}]")
    return c


def as_triple(value, name: str, limit: float | None = None) -> np.ndarray:
    """Three finite numbers (one is repeated), within ±``limit``, as (3,) float64."""
    if isinstance(value, (str, bytes)):
        raise InputError(f"{name} must be three numbers (r, g, b), got {_short(value)}")
    v = as_float_array(value, name, "three numbers (r, g, b)", limit)
    if v.shape == ():
        v = np.repeat(v, 3)
    if v.shape != (3,):
        raise InputError(f"{name} must be three finite numbers (r, g, b), got {_short(value)}")
    return v


def check_map(values, name: str, shape=None) -> np.ndarray:
    """A finite real H×W map (H×W×1 accepted), as float32.

    Parameters
    ----------
    values : array_like
    name : str
    shape : (H, W), optional
        The size the map must have.
    """
    a = np.asarray(values)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim != 2 or a.size == 0 or (shape is not None and a.shape != tuple(shape[:2])):
        size = "" if shape is None else f" matching the image {shape[0]}×{shape[1]}"
        raise InputError(f"{name} must be a non-empty H×W real array{size}, got shape "
                         f"{np.shape(values)}")
    return _finite_float32(a, name, "fuib")


def _finite_float32(a: np.ndarray, name: str, kinds: str) -> np.ndarray:
    """A real array of dtype kind among ``kinds``, finite, as contiguous float32."""
    if a.dtype.kind not in kinds:
        raise InputError(f"{name} must be a real array, got dtype {a.dtype}")
    a = np.ascontiguousarray(a, dtype=np.float32)
    if not np.isfinite(a).all():
        raise InputError(f"{name} contains NaN or infinite values")
    return a


# ------------------------------------------------------------------ images
def as_real_rgb(image, name: str = "image") -> np.ndarray:
    """Any finite real H×W×3 array (H, W ≥ 2), as contiguous float32: the
    vectorizer's working images, whose values may leave [0, 1]."""
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"{name} must be an H×W×3 RGB array (H, W ≥ 2), got shape {arr.shape}")
    return _finite_float32(arr, name, "fui")


def as_rgb(image, name: str = "image") -> np.ndarray:
    """Check one image and return it as a contiguous H×W×3 ``float32`` array.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        ``uint8`` (divided by 255) or floating point with values in [0, 1].
    name : str
        How the argument is called in error messages.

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
    except Exception:  # noqa: BLE001 - ragged lists and the like
        raise InputError(f"{name} must be an H×W×3 array, got {type(image).__name__}") from None
    dtype = array.dtype
    if dtype == np.bool_ or not (dtype == np.uint8 or np.issubdtype(dtype, np.floating)):
        raise InputError(f"{name} has dtype {dtype}; expected uint8 (0–255) "
                         "or float in [0, 1]")
    _check_rgb_shape(array.shape, name)
    if dtype == np.uint8:
        return np.ascontiguousarray(array, dtype=np.float32) / np.float32(255.0)
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} contains NaN or infinite values")
    lo, hi = float(array.min()), float(array.max())
    if lo < 0.0 or hi > 1.0:
        raise InputError(f"{name} has values outside [0, 1] (min {lo:.6g}, max {hi:.6g}); "
                         "float images must be sRGB in [0, 1]")
    return np.ascontiguousarray(array, dtype=np.float32)


def _check_rgb_shape(shape, name):
    if len(shape) == 2:
        raise InputError(f"{name} is a single-channel {_shape_text(shape)} image; "
                         "expected H×W×3 RGB")
    if len(shape) != 3:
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


def as_pair(a, b, names=("reference", "test")):
    """Check two images with :func:`as_rgb` and that their sizes agree."""
    a = as_rgb(a, names[0])
    b = as_rgb(b, names[1])
    if a.shape != b.shape:
        raise InputError(f"{names[0]} is {_shape_text(a.shape[:2])} but {names[1]} is "
                         f"{_shape_text(b.shape[:2])} (H×W); the images must have the same size")
    return a, b


def as_mask(mask, shape, name: str = "mask"):
    """Check an optional region mask for images of ``shape`` (H, W, ...).

    Returns None for ``mask=None``, else an (H, W) bool C-contiguous array.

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


def gray_to_rgb(image) -> np.ndarray:
    """An H×W or H×W×3 image as H×W×3 float32 (gray repeated), for display."""
    a = np.asarray(image, dtype=np.float32)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    return a


def as_ppd(ppd) -> float:
    """Check a FLIP pixels-per-degree value: a number in [:data:`MIN_PPD`, :data:`MAX_PPD`]."""
    if isinstance(ppd, (bool, np.bool_)) or not isinstance(ppd, numbers.Real):
        raise InputError(f"ppd must be a number, got {type(ppd).__name__}")
    try:
        value = float(ppd)
    except OverflowError:
        value = math.inf
    if not math.isfinite(value) or value <= 0.0:
        raise InputError(f"ppd must be a finite number > 0, got {value:g}")
    if not MIN_PPD <= value <= MAX_PPD:
        raise InputError(f"ppd must be between {MIN_PPD:g} and {MAX_PPD:g} pixels per degree "
                         f"(the range FLIP's filters support), got {value:g}")
    return value


# ------------------------------------------------------------------ memory
def memory_limit() -> int:
    """The memory budget in bytes: ``PVGCL_MAX_MEMORY`` or :data:`DEFAULT_MAX_MEMORY`."""
    text = os.environ.get(MEMORY_ENV, "").strip()
    if not text:
        return DEFAULT_MAX_MEMORY
    match = re.fullmatch(r"(\d+(?:\.\d*)?)\s*([KMGT]?)(?:i?B)?", text, flags=re.IGNORECASE)
    if match is None or float(match.group(1)) <= 0:
        raise InputError(f"{MEMORY_ENV}={text!r} is not a positive size (bytes, or a number "
                         "with K, M, G or T)")
    factor = 1024 ** " KMGT".index(match.group(2).upper() or " ")
    return int(float(match.group(1)) * factor)


def check_memory(estimate: float, what: str) -> None:
    """Refuse a job whose planned memory ``estimate`` (bytes) exceeds the budget.

    Raises
    ------
    InputError
        Naming the job, the estimate and the limit, and how to raise it.
    """
    limit = memory_limit()
    if estimate > limit:
        raise InputError(f"{what} needs about {_gib(estimate)} of memory, more than the limit "
                         f"of {_gib(limit)} (set {MEMORY_ENV}, e.g. {MEMORY_ENV}=32G, to allow "
                         "more)")


def check_job_memory(shape, bytes_per_pixel: int, what: str) -> None:
    """:func:`check_memory` of a job on an image or render of ``shape`` (H, W, ...)."""
    h, w = int(shape[0]), int(shape[1])
    check_memory(JOB_BASE_BYTES + bytes_per_pixel * h * w, f"{what} {w}×{h}")


def _gib(nbytes: float) -> str:
    return f"{nbytes / 1024 ** 3:.1f} GiB" if nbytes >= 1024 ** 3 else \
        f"{nbytes / 1024 ** 2:.0f} MiB"


# ------------------------------------------------------------------ paths
def as_path(path, what: str = "path"):
    """``path`` as a ``pathlib.Path``; a str or path-like only (not None, an int, …)."""
    from pathlib import Path
    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise InputError(f"{what} must be a file name, got {type(path).__name__} {_short(path)}")
    return Path(path)


def check_existing(path, what: str, folder: bool = False) -> None:
    """Refuse a given ``path`` that is not an existing file (or, with
    ``folder``, folder); None passes.

    Raises
    ------
    InputError
        Naming ``what`` and whether the path is missing or of the other kind.
    """
    if path is None or (os.path.isdir(path) if folder else os.path.isfile(path)):
        return
    if os.path.exists(path):
        kind = "a file, not a folder" if folder else "a directory, not a file"
        raise InputError(f"{what} {str(path)!r} is {kind}")
    raise InputError(f"{what} {str(path)!r} does not exist")


def check_not_input(output, inputs, what: str = "output") -> None:
    """Refuse writing ``output`` when it is the same file as one of ``inputs``.

    Raises
    ------
    InputError
        If ``output`` names (or links to) an existing input file.
    """
    if output is None:
        return
    out = os.path.realpath(os.fspath(output))
    for source in inputs:
        if source is None or not isinstance(source, (str, os.PathLike)):
            continue
        src = os.fspath(source)
        same = os.path.realpath(src) == out
        if not same and os.path.exists(out) and os.path.exists(src):
            try:
                same = os.path.samefile(src, out)
            except OSError:
                same = False
        if same:
            raise InputError(f"{what} {os.fspath(output)!r} is also an input; refusing to "
                             "overwrite it (choose another name)")
