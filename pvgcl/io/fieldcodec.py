"""The top level's storage in ``.pvg`` version 2: what the fields are Laplacians of.

A field's Laplacian ``f`` is stored through a *potential* ``p`` with
``Δp = f − mean(f)`` (the Neumann 5-point Δ).  The vectorizer knows it
exactly (:attr:`pvgcl.model.Field.potential`: ``I − I_rh`` for fPR and
``I_rh`` for rPR, checked against ``f``); for any other field it is solved
with a DCT (:func:`pvgcl.io.pvgfile.field_potential`).  Two images are coded:

``sum``   ``Σ p`` over the fields (for a portrait: the photo ``I``), *lossless*.
          When it lies on the 8-bit grid (a photo from an 8-bit file), as
          8-bit WebP lossless (libwebp's predictors and entropy coder, about
          0.75× the photo's PNG); otherwise as 16-bit PNG with step
          :data:`FINE_STEP` (32-bit integers beyond 16 colour units).
``fine``  ``p_fine`` (only when both fields are present), scaled into 8 bits
          (step ≤ 1/255) and coded as lossy WebP at ``quality``, or at the
          first of :data:`FALLBACK_QUALITIES` whose RMS error is within
          :data:`SPLIT_RMS_LIMIT`; when none is (fields that are not a
          photo's detail), or at ``quality`` 100, as WebP lossless (error at
          most half a step).  ``p_residual = sum − p_fine``.

Each field's colour offsets on the curve pixels (``boundary``) are stored as
a *rule* when the save finds it holds: ``"potential"`` (``b = p + c``, the
vectorizer's fPR offsets ``I − I_rh``) or ``"nearest"`` (``b`` is the curve
pixels' ``p + c − values`` extended to the grid by the nearest curve pixel,
the vectorizer's rPR offsets); else as a quantized grid like version 1.

Error.  Decoded with the rules, the render at the fields' stored
coefficients 1 (base + top, and all levels) depends on the ``sum`` image
only: it is the original render up to the ``sum`` error, which is float
rounding on the 8-bit grid (a portrait's base + top is the photo, bit for
bit before the solver's tolerance) and at most ``FINE_STEP / 2`` otherwise.
The split between the two fields, which DC + rPR and a fine coefficient
≠ 1 show, carries the ``fine`` image's coding error (on portraits, WebP at
quality 90: RMS 0.4–0.7/255, at most :data:`SPLIT_RMS_LIMIT`; see the README
for measured FLIP).
"""
from __future__ import annotations

import io

import cv2
import numpy as np

from ..channels import channel_range
from ..errors import InputError, PVGFormatError
from ..laplacian import laplacian_host as laplacian
from ..strips import by_strips

#: Step of the lossless 16-bit ``sum`` image when it is not on the 8-bit grid.
FINE_STEP = 1.0 / 4080.0
#: A potential within this (in 8-bit steps) of the 8-bit grid is stored as 8 bits.
GRID_TOLERANCE = 0.02
#: Largest ``|Δp − f|`` for a field's given potential to be used.
POTENTIAL_TOLERANCE = 2e-5
#: Largest error for a boundary rule to be used instead of a stored grid.
RULE_TOLERANCE = 2e-5
#: Default WebP quality of the ``fine`` image (100 = lossless).
DEFAULT_QUALITY = 90
#: A lossy ``fine`` image whose RMS error exceeds this is coded again at the next of
#: :data:`FALLBACK_QUALITIES`, and stored lossless when none is within it.
SPLIT_RMS_LIMIT = 1.0 / 255.0
FALLBACK_QUALITIES = (95, 98)
#: The ``fine`` image is scaled by at most this into its 8 bits.
MAX_FINE_SCALE = 4.0


# ------------------------------------------------------------------ planes
def add_constant(image: np.ndarray, constant, out=None) -> np.ndarray:
    """``image + constant``: an H×W×3 float32 image plus one number per channel.

    The same float32 sums as numpy's broadcast, which loops over the last
    axis of 3 and takes several times as long at a megapixel.
    """
    scalar = tuple(float(v) for v in np.asarray(constant, dtype=np.float32)) + (0.0,)
    return cv2.add(image, scalar, dst=out)


def _channel_range(p: np.ndarray):
    """Per-channel minimum and maximum of an H×W×3 image (float64 (3,) each)."""
    low, high = channel_range(p)
    return low.astype(np.float64), high.astype(np.float64)


#: The grid offset is measured on every GRID_SAMPLE-th row and column.
GRID_SAMPLE = 7


def _grid_offset(samples: np.ndarray) -> np.ndarray:
    """Per-channel shift (in steps) that puts ``samples`` (h×w×C, in steps) nearest to integers."""
    angle = 2 * np.pi * samples.reshape(-1, samples.shape[2])
    phase = np.arctan2(np.sin(angle).mean(0), np.cos(angle).mean(0)) / (2 * np.pi)
    return -phase


def _webp(image: np.ndarray, quality: int) -> bytes:
    # the plugin by name: a format Pillow has not registered makes it import
    # every plugin it has first (a batch worker's first save)
    from PIL import Image, WebPImagePlugin  # noqa: F401
    buffer = io.BytesIO()
    if quality >= 100:
        Image.fromarray(image).save(buffer, "WEBP", lossless=True, method=0, quality=0, exact=True)
    else:
        Image.fromarray(image).save(buffer, "WEBP", quality=int(quality), method=0)
    return buffer.getvalue()


def encode_plane(p: np.ndarray, *, lossless: bool, quality: int = 100, center=None):
    """Code an H×W×3 image ``p`` (colour units); returns ``(spec, bytes)``.

    ``spec`` holds the codec, step and per-channel offset such that the
    decoded image is ``(stored − offset)·step``.  The per-pixel work runs on
    row strips (:func:`pvgcl.strips.by_strips`, the same values).
    """
    p = np.asarray(p, dtype=np.float32)
    if lossless:
        # fl(255·x) is monotonic: the range of the units is the units of the range
        offset = _grid_offset(p[::GRID_SAMPLE, ::GRID_SAMPLE] * np.float32(255.0))
        low = np.rint((_channel_range(p)[0].astype(np.float32) * np.float32(255.0)) + offset)
        offset = (offset - low).astype(np.float32)  # the smallest value becomes 0
        errors = []
        q = by_strips(lambda rows: _on_grid(rows, offset, errors), [p])
        # the largest distance to the grid and the largest rounded value
        if max(e for e, _ in errors) <= GRID_TOLERANCE and max(m for _, m in errors) <= 255:
            spec = {"codec": "webp", "step": 1 / 255, "offset": offset.tolist()}
            return spec, _webp(q, 100)
        return _png16(p.astype(np.float64), FINE_STEP)
    low, high = _channel_range(p)
    center = (low + high) / 2 if center is None else np.asarray(center, np.float64)
    spread = max(np.abs(high - center).max(), np.abs(low - center).max()) * 255.0
    scale = MAX_FINE_SCALE if spread == 0 else min(MAX_FINE_SCALE, 127.0 / spread)
    if scale < 1:  # not a colour-sized image: keep it lossless at the fine step
        return _png16(p.astype(np.float64), FINE_STEP)
    step = 1.0 / (255.0 * scale)
    offset = 128.0 - center / step
    q = by_strips(lambda rows: np.clip(np.rint(add_constant(rows * np.float32(1 / step), offset)),
                                       0, 255).astype(np.uint8), [p])
    spec = {"codec": "webp", "step": step, "offset": offset.tolist()}
    # a detail-rich portrait may need a higher quality to stay within the RMS
    # limit; a field that is not a photo's detail (noise) is stored lossless
    for level in [quality] + [v for v in FALLBACK_QUALITIES if quality < v < 100]:
        data = _webp(q, level)
        decoded = by_strips(lambda rows: _from_steps(rows, offset, step), [_decode_own_webp(data)])
        rms = cv2.norm(decoded, p, cv2.NORM_L2) / np.sqrt(p.size)
        if rms <= SPLIT_RMS_LIMIT:
            return dict(spec, lossy_rms=rms, quality=level), data
    return spec, _webp(q, 100)


def _on_grid(rows: np.ndarray, offset: np.ndarray, errors: list) -> np.ndarray:
    """Rows of colours in [0, 1] as 8-bit steps ``rint(255·rows + offset)``;
    appends their largest distance to those steps and largest step to ``errors``."""
    shifted = add_constant(rows * np.float32(255.0), offset)
    q = np.rint(shifted)
    errors.append((cv2.norm(shifted, q, cv2.NORM_INF), float(q.max(initial=0))))
    return q.astype(np.uint8)


def _png16(p: np.ndarray, step: float):
    low = np.floor(_channel_range(p)[0] / step)
    q = np.rint(p / step - low)
    if q.max() <= 65535:
        ok, data = cv2.imencode(".png", q.astype(np.uint16), [cv2.IMWRITE_PNG_COMPRESSION, 1])
        return {"codec": "png16", "step": step, "offset": (-low).tolist()}, data.tobytes()
    if q.max() > np.iinfo(np.int32).max:
        raise InputError("a field is too large to store; it is not made of colours or "
                         "their Laplacians")
    # far beyond colours (an edited or synthetic field): 32-bit integers, deflated by the zip
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, q.astype("<i4"), allow_pickle=False)
    return {"codec": "npy32", "step": step, "offset": (-low).tolist()}, buffer.getvalue()


def _read_npy32(data: bytes, shape) -> np.ndarray:
    handle = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(handle)
        if version != (1, 0):
            raise PVGFormatError(f"a field array has .npy version {version}; expected 1.0")
        array_shape, fortran, dtype = np.lib.format.read_array_header_1_0(handle)
    except ValueError as exc:
        raise PVGFormatError(f"a field array is not a valid .npy array: {exc}") from None
    if dtype != np.dtype("<i4") or fortran or tuple(array_shape) != tuple(shape):
        raise PVGFormatError(f"a field array is {dtype} {tuple(array_shape)}"
                             f"{' (Fortran order)' if fortran else ''}; expected int32 {tuple(shape)}")
    body = data[handle.tell():]
    if len(body) != int(np.prod(shape)) * 4:
        raise PVGFormatError("a field array is truncated")
    return np.frombuffer(body, dtype="<i4").reshape(shape)


def decode_plane(spec: dict, data: bytes, shape) -> np.ndarray:
    """Inverse of :func:`encode_plane`: the H×W×3 float32 image."""
    codec, step, offset = spec.get("codec"), spec.get("step"), spec.get("offset")
    if not isinstance(step, (int, float)) or not 0 < step < 1:
        raise PVGFormatError(f"invalid step {step!r}")
    offset = np.asarray(offset, dtype=np.float64) if isinstance(offset, list) else None
    if offset is None or offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise PVGFormatError("'offset' must be three finite numbers")
    if codec == "webp":
        stored = _read_webp(data, shape)
    elif codec == "png16":
        stored = _read_png16(data, shape)
    elif codec == "npy32":
        stored = _read_npy32(data, shape)
    else:
        raise PVGFormatError(f"unknown image codec {codec!r}")
    if codec != "webp":  # fine steps: keep the precision
        return ((stored.astype(np.float64) - offset) * step).astype(np.float32)
    return by_strips(lambda rows: _from_steps(rows, offset, step), [stored])


def _from_steps(stored: np.ndarray, offset: np.ndarray, step: float) -> np.ndarray:
    image = add_constant(stored.astype(np.float32), -offset.astype(np.float32))
    return cv2.multiply(image, float(np.float32(step)), dst=image)


def _decode_own_webp(data: bytes) -> np.ndarray:
    """The RGB pixels of a WebP image :func:`_webp` just coded, by OpenCV's
    libwebp: the same pixels as :func:`_read_webp` (tests/test_pvgfile.py),
    which a loader uses and which checks the header of a file it did not
    write, in half the time (Pillow's WebP decoder goes through its animation
    decoder, RGBA)."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
    if image is None:
        raise InputError("a field image could not be decoded after coding it")
    return image


def _read_webp(data: bytes, shape) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError, WebPImagePlugin  # noqa: F401
    try:
        image = Image.open(io.BytesIO(data), formats=["WEBP"])
        # the header is read, the pixels not yet: check before decoding
        if image.size != (shape[1], shape[0]) or image.mode != "RGB":
            raise PVGFormatError(f"a field image is {image.size[0]}×{image.size[1]} {image.mode}, "
                                 f"the manifest says {shape[1]}×{shape[0]} RGB")
        return np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise PVGFormatError(f"a field image is not a readable WebP: {exc}") from None


def _read_png16(data: bytes, shape) -> np.ndarray:
    # IHDR: 8-byte signature, length, "IHDR", width, height, bit depth, colour type
    if len(data) < 33 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise PVGFormatError("a field image is not a PNG")
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if (height, width) != tuple(shape[:2]) or data[24] != 16 or data[25] != 2:
        raise PVGFormatError(f"a field PNG is {width}×{height} ({data[24]}-bit, type {data[25]}), "
                             f"expected {shape[1]}×{shape[0]} 16-bit RGB")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.shape != tuple(shape) or image.dtype != np.uint16:
        raise PVGFormatError("a field PNG is damaged")
    return image


# -------------------------------------------------------------- potentials
def potential_of(field, field_potential):
    """``(p, mean)``: the field's potential and ``mean(f)``, ``Δp = f − mean``.

    Uses ``field.potential`` when its Laplacian matches ``field.laplacian``
    within :data:`POTENTIAL_TOLERANCE`, else solves with ``field_potential``.
    """
    f = field.laplacian
    if field.potential is not None:
        p = field.potential
        if cv2.norm(laplacian(p), f, cv2.NORM_INF) <= POTENTIAL_TOLERANCE:
            return p, np.zeros(3)
    p, mean = field_potential(f)
    return p.astype(np.float32), mean


def boundary_rule(boundary, p, mask, values):
    """The rule that rebuilds ``boundary`` from the potential, or None.

    Returns ``{"rule": "potential" | "nearest", "constant": c}`` for the
    first rule within :data:`RULE_TOLERANCE` of ``boundary`` everywhere.
    """
    b = np.asarray(boundary, dtype=np.float32)
    if b is p:   # the potential is the boundary itself (the fPR offsets): c = 0 exactly
        return {"rule": "potential", "constant": [0.0, 0.0, 0.0]}
    # every 8th row first: where the rule fails there, the whole check is skipped
    low, high = _channel_range(cv2.subtract(b[::8], p[::8]))
    if (high - low).max() <= 2 * RULE_TOLERANCE:
        difference = cv2.subtract(b, p)
        c = np.asarray(cv2.mean(difference)[:3])
        if cv2.norm(add_constant(difference, -c), cv2.NORM_INF) <= RULE_TOLERANCE:
            return {"rule": "potential", "constant": c.tolist()}
    if mask.any():
        from ..vectorization.fields import mask_values, nearest_fill_error
        # p − values on the curve pixels alone (the same float32 differences)
        source = cv2.subtract(mask_values(p, mask), mask_values(values, mask))
        if np.array_equal(mask_values(b, mask).view(np.uint32), source.view(np.uint32)):
            # b is p − values on every curve pixel, bit for bit (the vectorizer's
            # rPR offsets): their differences are +0, and so is their mean
            on = np.zeros(3)
        else:
            on = np.asarray(cv2.mean(cv2.subtract(b, cv2.subtract(p, values)),
                                     mask=np.asarray(mask, dtype=bool).view(np.uint8))[:3])
        # what apply_rule rebuilds: the fill of p − values + on from the curve
        # pixels, compared without writing it out
        if nearest_fill_error(add_constant(source, on), mask, b) <= RULE_TOLERANCE:
            return {"rule": "nearest", "constant": on.tolist()}
    return None


def apply_rule(spec: dict, p: np.ndarray, base, nearest_fill) -> np.ndarray:
    """Rebuild a boundary from its rule (``base()`` gives the curves' mask and values)."""
    c = spec.get("constant")
    c = np.asarray(c, dtype=np.float64) if isinstance(c, list) else None
    if c is None or c.shape != (3,) or not np.all(np.isfinite(c)):
        raise PVGFormatError("a boundary rule's 'constant' must be three finite numbers")
    if spec.get("rule") == "potential":
        return add_constant(p, c)
    if spec.get("rule") == "nearest":
        mask, values = base()
        source = cv2.subtract(p, values)
        return nearest_fill(add_constant(source, c, out=source), mask)
    raise PVGFormatError(f"unknown boundary rule {spec.get('rule')!r}")
