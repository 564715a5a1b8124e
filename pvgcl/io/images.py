"""Raster image input and output.

Every image pvgcl works on is an ``H×W×3`` float32 array of linear-in-file
(i.e. not re-gamma'd) RGB values in ``[0, 1]``.  :func:`read_image` turns
whatever a user hands in -- an array or a file -- into that form or raises
:class:`pvgcl.errors.InputError` with a message that says what is wrong.

Decoding policy
---------------
* The header is read with Pillow first, so oversized files are refused before
  any pixel is decoded and the EXIF orientation tag is known.
* PNG and TIFF are decoded with OpenCV (``IMREAD_UNCHANGED``) because Pillow
  silently reduces 16-bit RGB(A) PNGs to 8 bits; everything else (JPEG, WebP,
  BMP, ...) is decoded with Pillow.
* The EXIF orientation (tag 274) is always applied, whichever decoder ran.
* Grayscale becomes three equal channels.  An alpha channel is composited on
  white (``rgb·α + (1 − α)``) and a :class:`UserWarning` says so, because the
  vectorizer has no notion of transparency.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from .._validate import MAX_PIXELS, MAX_SIDE, check_image_size
from .atomic import atomic_write

# MAX_SIDE (16384), MAX_PIXELS (64 Mi pixels) and the 16 px minimum: pvgcl._validate.
#: How far outside [0, 1] a float input may stray (rounding noise) before it
#: is refused; values within the tolerance are clipped.
FLOAT_TOLERANCE = 1e-6
#: Highest label id of the CelebAMask-HQ face-parsing classes (0 … 18).
MAX_LABEL = 18

_EXIF_ORIENTATION = 0x0112
_CV2_FORMATS = ("PNG", "TIFF")


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
def _check_layout(arr: np.ndarray, what: str) -> None:
    """Refuse shapes that are not H×W, H×W×1, H×W×3 or H×W×4."""
    if arr.size == 0:
        raise InputError(f"{what} is empty (shape {arr.shape})")
    if arr.ndim not in (2, 3):
        raise InputError(f"{what} has {arr.ndim} dimensions (shape {arr.shape}); expected an "
                         "H×W grayscale or H×W×C colour image")
    if arr.ndim == 3:
        channels = arr.shape[2]
        if channels not in (1, 3, 4):
            if arr.shape[0] in (1, 3, 4) and arr.shape[0] < min(arr.shape[1:]):
                raise InputError(f"{what} has shape {arr.shape}, which looks channels-first "
                                 "(C×H×W); pass an H×W×C array, e.g. "
                                 "np.moveaxis(image, 0, -1)")
            raise InputError(f"{what} has {channels} channels (shape {arr.shape}); expected 1 "
                             "(gray), 3 (RGB) or 4 (RGBA)")


def _to_unit_float(arr: np.ndarray, what: str) -> np.ndarray:
    """Scale uint8/uint16 to [0, 1]; check a float array is finite and in range."""
    kind = arr.dtype.kind
    if arr.dtype in (np.uint8, np.uint16):
        # divided in place: one megapixel array fewer to allocate and fault in
        out = arr.astype(np.float32)
        out /= np.float32(255.0 if arr.dtype == np.uint8 else 65535.0)
        return out
    if kind == "f":
        out = arr.astype(np.float32, copy=False)
        if not np.isfinite(out).all():
            bad = int(np.count_nonzero(~np.isfinite(out)))
            raise InputError(f"{what} contains {bad} NaN or infinite values")
        if out.ndim in (2, 3) and out.size and out.flags.c_contiguous:
            import cv2  # both in one pass (exact: minMaxLoc keeps the values)
            lo, hi = cv2.minMaxLoc(out.reshape(out.shape[0], -1))[:2]
        else:
            lo, hi = float(out.min()), float(out.max())
        if lo < -FLOAT_TOLERANCE or hi > 1.0 + FLOAT_TOLERANCE:
            raise InputError(f"{what} is a float image with values in [{lo:.6g}, {hi:.6g}]; "
                             "float images must lie in [0, 1] (divide 8-bit data by 255)")
        return np.clip(out, 0.0, 1.0)
    if kind == "b":
        raise InputError(f"{what} has dtype bool; expected uint8, uint16 or float in [0, 1]")
    if kind in ("c", "O", "U", "S", "V", "M", "m"):
        raise InputError(f"{what} has dtype {arr.dtype}; expected uint8, uint16 or float "
                         "in [0, 1]")
    raise InputError(f"{what} has dtype {arr.dtype}; only uint8, uint16 and float in [0, 1] "
                     "are accepted (convert other integer types explicitly)")


def _to_rgb(arr: np.ndarray, what: str) -> np.ndarray:
    """H×W, H×W×1, H×W×3 or H×W×4 float → contiguous H×W×3 float32."""
    if arr.ndim == 2:
        arr = arr[:, :, None]
    channels = arr.shape[2]
    if channels == 1:
        return np.ascontiguousarray(np.repeat(arr, 3, axis=2), dtype=np.float32)
    if channels == 4:
        alpha = arr[:, :, 3:4]
        if np.any(alpha < 1.0):
            warnings.warn(f"{what} has an alpha channel; it was composited on white",
                          UserWarning, stacklevel=3)
        arr = arr[:, :, :3] * alpha + (1.0 - alpha)
        arr = np.clip(arr, 0.0, 1.0)
    return np.ascontiguousarray(arr, dtype=np.float32)


def _validate_array(arr, what: str = "image") -> np.ndarray:
    if not isinstance(arr, np.ndarray):
        raise InputError(f"{what} must be a numpy array or a path, not {type(arr).__name__}")
    if arr.dtype.kind in ("b", "c", "O", "U", "S", "V", "M", "m"):
        _to_unit_float(arr, what)  # raises with the dtype message
    _check_layout(arr, what)
    check_image_size(arr.shape[0], arr.shape[1], what, MAX_PIXELS)
    return _to_rgb(_to_unit_float(arr, what), what)


# --------------------------------------------------------------------------
# file decoding
# --------------------------------------------------------------------------
def _orient(arr: np.ndarray, orientation: int) -> np.ndarray:
    """Apply an EXIF orientation (1…8) to an H×W[×C] array (as Pillow does)."""
    if orientation == 2:
        return arr[:, ::-1]
    if orientation == 3:
        return arr[::-1, ::-1]
    if orientation == 4:
        return arr[::-1]
    if orientation == 5:
        return arr.swapaxes(0, 1)
    if orientation == 6:
        return np.rot90(arr, -1)
    if orientation == 7:
        return arr[::-1, ::-1].swapaxes(0, 1)
    if orientation == 8:
        return np.rot90(arr, 1)
    return arr


def _open_header(path: Path):
    """Open ``path`` with Pillow (header only) or raise InputError."""
    from PIL import Image, UnidentifiedImageError

    if not path.exists():
        raise InputError(f"image file {str(path)!r} does not exist")
    if not path.is_file():
        raise InputError(f"image path {str(path)!r} is not a file")
    try:
        with warnings.catch_warnings():
            # Our own size limit (below) is stricter than Pillow's bomb warning.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            return Image.open(path)
    except Image.DecompressionBombError:
        raise InputError(f"image file {str(path)!r} is too large; the limit is {MAX_PIXELS} "
                         "pixels (pvgcl.io.images.MAX_PIXELS)") from None
    except UnidentifiedImageError:
        raise InputError(f"{str(path)!r} is not a readable image (unknown or corrupt format)") \
            from None
    except OSError as exc:
        raise InputError(f"image file {str(path)!r} is truncated or corrupt ({exc})") from None


def _png_metadata_after_pixels(path: Path) -> bool:
    """Whether a PNG has chunks other than IDAT/IEND after its first IDAT (or
    cannot be walked): only then can its EXIF or XMP lie beyond the header."""
    try:
        with open(path, "rb") as handle:
            handle.seek(8)                      # the signature
            seen_pixels = False
            while True:
                head = handle.read(8)
                if len(head) < 8:
                    return True
                kind = head[4:]
                if kind == b"IEND":
                    return False
                if kind == b"IDAT":
                    seen_pixels = True
                elif seen_pixels:
                    return True
                handle.seek(int.from_bytes(head[:4], "big") + 4, os.SEEK_CUR)  # data + CRC
    except OSError:
        return True


def _orientation_of(im, path: Path | None = None) -> int:
    from PIL import Image
    try:
        if (path is not None and im.format == "PNG" and "exif" not in im.info
                and not _png_metadata_after_pixels(path)):
            # Pillow would decode the whole PNG looking for a late EXIF chunk
            exif = Image.Image.getexif(im)
        else:
            exif = im.getexif()
        value = int(exif.get(_EXIF_ORIENTATION, 1))
    except Exception:  # a malformed EXIF block must not make the image unreadable
        return 1
    return value if 1 <= value <= 8 else 1


#: Sample types OpenCV's channel reorderings take.
_CVT_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))


def _decode_cv2(path: Path) -> np.ndarray | None:
    """Decode PNG/TIFF at full bit depth; None if OpenCV cannot."""
    import cv2

    # cv2.imread mishandles non-ASCII paths on some platforms; decode bytes instead.
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError:
        return None
    arr = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if arr is None:
        return None
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        if arr.dtype in _CVT_DTYPES:
            # the same permutation, contiguous: numpy's copy of a reversed
            # channel view took 5 ms at 1 Mpx where cvtColor takes 0.2
            return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB if arr.shape[2] == 3 else cv2.COLOR_BGRA2RGBA)
        arr = arr[:, :, ::-1] if arr.shape[2] == 3 else arr[:, :, [2, 1, 0, 3]]
    return arr


def _decode_pillow(im, path: Path) -> np.ndarray:
    """Decode with Pillow into uint8/uint16/float arrays (orientation not applied)."""
    try:
        im.load()
    except OSError as exc:
        raise InputError(f"image file {str(path)!r} is truncated or corrupt ({exc})") from None
    mode = im.mode
    if mode in ("RGB", "L", "RGBA"):
        return np.asarray(im)
    if mode == "LA":
        return np.asarray(im.convert("RGBA"))
    if mode in ("P", "PA"):
        has_alpha = "transparency" in im.info or mode == "PA"
        return np.asarray(im.convert("RGBA" if has_alpha else "RGB"))
    if mode.startswith("I;16"):
        return np.asarray(im).astype(np.uint16)
    if mode == "I":
        arr = np.asarray(im)
        if arr.min() < 0 or arr.max() > 65535:
            raise InputError(f"image file {str(path)!r} holds 32-bit integer samples outside "
                             "the 16-bit range; convert it to 8 or 16 bits")
        return arr.astype(np.uint16)
    if mode == "F":
        return np.asarray(im, dtype=np.float32)
    if mode == "1":
        return np.asarray(im.convert("L"))
    return np.asarray(im.convert("RGB"))


_TIFF_MAGIC = (b"II*\x00", b"MM\x00*")
#: TIFF SampleFormat tag values: unsigned integer, signed integer, float.
_TIFF_SAMPLE_KINDS = {1: "unsigned integer", 2: "signed integer", 3: "float"}


def _tiff_header(path: Path):
    """``(width, height, kind, bits)`` of a TIFF's first image, from its tags
    only, or None when ``path`` is not a TIFF or its header is unreadable."""
    from PIL import TiffImagePlugin

    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
            if head[:4] not in _TIFF_MAGIC:
                return None
            ifd = TiffImagePlugin.ImageFileDirectory_v2(head)
            handle.seek(ifd.next)
            ifd.load(handle)
        width, height = int(ifd[256]), int(ifd[257])
        bits = ifd.get(258, (1,))
        kind = ifd.get(339, (1,))
    except Exception:  # noqa: BLE001 - any damage: let the caller report the file
        return None
    first = lambda v: int(v[0] if isinstance(v, tuple) else v)  # noqa: E731
    return width, height, _TIFF_SAMPLE_KINDS.get(first(kind), "unknown"), first(bits)


def _read_tiff_cv2(path: Path) -> np.ndarray:
    """A TIFF Pillow cannot open (float or 32-bit samples in colour), decoded by
    OpenCV after its size is checked from the header."""
    header = _tiff_header(path)
    if header is None:
        raise InputError(f"{str(path)!r} is not a readable image (unknown or corrupt format)")
    width, height, kind, bits = header
    check_image_size(height, width, f"image file {str(path)!r}", MAX_PIXELS)
    arr = _decode_cv2(path)
    if arr is None:
        raise InputError(f"image file {str(path)!r} is a TIFF of {bits}-bit {kind} samples, "
                         "which cannot be decoded; use 8 or 16-bit integers or 32-bit floats")
    if arr.dtype.kind in "iu" and arr.dtype not in (np.uint8, np.uint16):
        if arr.min() < 0 or arr.max() > 65535:
            raise InputError(f"image file {str(path)!r} holds {arr.dtype} samples outside the "
                             "16-bit range; convert it to 8 or 16 bits")
        arr = arr.astype(np.uint16)
    return arr


def _read_file(path: Path) -> tuple[np.ndarray, int]:
    """Decoded pixels (any supported dtype/layout) and the EXIF orientation."""
    try:
        im = _open_header(path)
    except InputError:
        if _tiff_header(path) is None:
            raise
        return _read_tiff_cv2(path), 1
    with im:
        width, height = im.size
        check_image_size(height, width, f"image file {str(path)!r}", MAX_PIXELS)
        orientation = _orientation_of(im, path)
        arr = _decode_cv2(path) if im.format in _CV2_FORMATS else None
        if arr is None:
            arr = _decode_pillow(im, path)
    return arr, orientation


def _as_path(source) -> Path | None:
    if isinstance(source, (str, os.PathLike)):
        return Path(source)
    return None


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------
def image_shape(source) -> tuple:
    """``(height, width)`` of an image array or file, from the header only
    (EXIF orientation applied), so that a job can be sized before decoding.

    Raises
    ------
    InputError
        As :func:`read_image` does for a missing, unreadable or oversized file.
    """
    path = _as_path(source)
    if path is None:
        shape = np.shape(source)
        return tuple(int(s) for s in shape[:2]) if len(shape) >= 2 else (0, 0)
    try:
        im = _open_header(path)
    except InputError:
        header = _tiff_header(path)            # a TIFF only OpenCV decodes
        if header is None:
            raise
        check_image_size(header[1], header[0], f"image file {str(path)!r}", MAX_PIXELS)
        return header[1], header[0]
    with im:
        width, height = im.size
        check_image_size(height, width, f"image file {str(path)!r}", MAX_PIXELS)
        if _orientation_of(im, path) >= 5:           # a quarter turn swaps the sides
            width, height = height, width
    return height, width


def read_image(source) -> np.ndarray:
    """Read or validate an RGB image.

    Parameters
    ----------
    source : str, os.PathLike or numpy.ndarray
        A path to a PNG, JPEG, TIFF or WebP file (8 or 16 bits per sample;
        anything else Pillow decodes is accepted too), or an array of shape
        ``H×W`` (gray), ``H×W×1``, ``H×W×3`` (RGB) or ``H×W×4`` (RGBA) with
        dtype uint8, uint16 or float in ``[0, 1]``.

    Returns
    -------
    numpy.ndarray
        ``H×W×3`` float32, C-contiguous, values in ``[0, 1]``.  A fresh array:
        the caller may modify it.  EXIF orientation is applied; gray is
        replicated to three channels; alpha is composited on white (with a
        ``UserWarning``).

    Raises
    ------
    InputError
        If the file is missing, not an image, truncated or corrupt; if the
        image is empty, smaller than 16×16, wider or taller than
        :data:`MAX_SIDE`, or larger than :data:`MAX_PIXELS` (checked from the
        header, before decoding); if the array has the wrong number of
        dimensions or channels (including channels-first ``C×H×W``), an
        unsupported dtype (bool, complex, object, signed or 32-bit integers),
        NaN/inf values, or float values outside ``[0, 1]`` by more than
        :data:`FLOAT_TOLERANCE`.
    """
    path = _as_path(source)
    if path is None:
        return _validate_array(source, "image")
    arr, orientation = _read_file(path)
    what = f"image file {str(path)!r}"
    _check_layout(arr, what)
    return _to_rgb(_to_unit_float(np.ascontiguousarray(_orient(arr, orientation)), what), what)


def write_image(path, image, bits: int = 8) -> None:
    """Write an image as PNG, atomically.

    The data go to a temporary file in the destination folder which then
    replaces ``path`` in one ``os.replace`` step, so a crash or a full disk
    never leaves a half-written PNG behind (nor touches an existing file).

    Parameters
    ----------
    path : str or os.PathLike
        Destination; must end in ``.png``.  Its folder must exist.
    image : numpy.ndarray
        Anything :func:`read_image` accepts as an array (typically ``H×W×3``
        float32 in ``[0, 1]``).
    bits : {8, 16}
        Bits per sample in the file.

    Raises
    ------
    InputError
        For a bad image, a suffix other than ``.png``, ``bits`` not 8 or 16,
        a missing folder, or when the file cannot be written.
    """
    import cv2

    path = Path(path)
    if bits not in (8, 16):
        raise InputError(f"bits must be 8 or 16, not {bits!r}")
    if path.suffix.lower() != ".png":
        raise InputError(f"write_image writes PNG files only; {str(path)!r} does not end "
                         "in .png")
    rgb = _validate_array(image, "image to write")
    scale, dtype = (255.0, np.uint8) if bits == 8 else (65535.0, np.uint16)
    quantised = np.round(rgb * scale).astype(dtype)
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(quantised[:, :, ::-1]))
    if not ok:  # pragma: no cover - OpenCV only fails here on exhausted memory
        raise InputError(f"cannot encode {str(path)!r} as PNG")
    atomic_write(path, lambda handle: handle.write(encoded.tobytes()))


def read_label_map(source, shape) -> np.ndarray:
    """Read a face-parsing label map and resize it to an image's size.

    Parameters
    ----------
    source : str, os.PathLike or numpy.ndarray
        A single-channel image file (gray or palette PNG; a colour file is
        accepted only if its three channels are equal) or a 2-D integer array
        of CelebAMask-HQ label ids 0 … 18 (0 background, 1 skin, 2 nose,
        3 eyeglasses, 4/5 eyes, 6/7 brows, 8/9 ears, 10 mouth, 11/12 lips,
        13 hair, 14 hat, 15 earring, 16 necklace, 17 neck, 18 cloth).  Float
        arrays are accepted when every value is a whole number.
    shape : tuple of int
        The target ``(H, W)`` (further entries, e.g. channels, are ignored).

    Returns
    -------
    numpy.ndarray
        ``H×W`` uint8 label ids, resized with nearest-neighbour sampling
        (pixel-centre aligned) when the map's size differs.

    Raises
    ------
    InputError
        If the source is unreadable, not 2-D, holds non-integer or negative
        values or ids above 18, or ``shape`` is not a valid size.
    """
    import cv2

    try:
        height, width = int(shape[0]), int(shape[1])
    except (TypeError, ValueError, IndexError):
        raise InputError(f"shape must be (H, W), not {shape!r}") from None
    if height <= 0 or width <= 0:
        raise InputError(f"shape must be positive, not {shape!r}")
    path = _as_path(source)
    what = "label map" if path is None else f"label map {str(path)!r}"
    if path is None:
        if not isinstance(source, np.ndarray):
            raise InputError(f"label map must be a numpy array or a path, not "
                             f"{type(source).__name__}")
        arr = source
    else:
        arr = _read_label_file(path, what)
    labels = _label_ids(_one_channel(arr, what), what)
    if labels.shape != (height, width):
        labels = cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    return np.ascontiguousarray(labels)


def _read_label_file(path, what) -> np.ndarray:
    """The label map file's array, oriented (palette maps keep their indices)."""
    im = _open_header(path)
    with im:
        w0, h0 = im.size
        if w0 * h0 > MAX_PIXELS or max(w0, h0) > MAX_SIDE:
            raise InputError(f"{what} is {w0}×{h0} pixels, larger than the limit")
        orientation = _orientation_of(im)
        try:
            im.load()
        except OSError as exc:
            raise InputError(f"{what} is truncated or corrupt ({exc})") from None
        # Palette ("P") maps keep their indices: those are the label ids.
        arr = np.asarray(im)
    return np.ascontiguousarray(_orient(arr, orientation))


def _one_channel(arr, what) -> np.ndarray:
    """The H×W channel of a label map array (a colour one must be gray)."""
    if arr.size == 0:
        raise InputError(f"{what} is empty (shape {arr.shape})")
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        rgb = arr[:, :, :3]
        if not (np.array_equal(rgb[:, :, 0], rgb[:, :, 1])
                and np.array_equal(rgb[:, :, 0], rgb[:, :, 2])):
            raise InputError(f"{what} is a colour image; expected one channel of label ids "
                             "0–18 (save it as a gray or palette PNG)")
        arr = rgb[:, :, 0]
    elif arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise InputError(f"{what} has shape {arr.shape}; expected an H×W array of label ids")
    return arr


def _label_ids(arr, what) -> np.ndarray:
    """The label ids of an H×W array as uint8, checked to be whole numbers 0–18."""
    kind = arr.dtype.kind
    if kind == "f":
        if not np.isfinite(arr).all() or not np.array_equal(arr, np.round(arr)):
            raise InputError(f"{what} holds non-integer values; label ids are whole numbers "
                             "0–18")
    elif kind not in ("u", "i"):
        raise InputError(f"{what} has dtype {arr.dtype}; label ids must be integers 0–18")
    lo, hi = arr.min(), arr.max()
    if lo < 0:
        raise InputError(f"{what} holds negative values (min {lo}); label ids are 0–18")
    if hi > MAX_LABEL:
        raise InputError(f"{what} holds label {int(hi)}; CelebAMask-HQ ids are 0–{MAX_LABEL}")
    return arr.astype(np.uint8)
