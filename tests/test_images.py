"""pvgcl.io.images: reading, validating and writing raster images."""
import os
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageOps

from pvgcl.errors import InputError
from pvgcl.io import images
from pvgcl.io.images import read_image, read_label_map, write_image

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _raises(message, fn, *args, **kwargs):
    with pytest.raises(InputError, match=re.escape(message)):
        fn(*args, **kwargs)


# -- arrays -------------------------------------------------------------------
def test_uint8_uint16_float_and_gray():
    rng = np.random.default_rng(0)
    a8 = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    out = read_image(a8)
    assert out.dtype == np.float32 and out.shape == (20, 30, 3) and out.flags.c_contiguous
    np.testing.assert_allclose(out, a8 / 255.0, atol=1e-7)
    a16 = rng.integers(0, 65536, (20, 30, 3), dtype=np.uint16)
    np.testing.assert_allclose(read_image(a16), a16 / 65535.0, atol=1e-7)
    gray = rng.random((20, 30))
    out = read_image(gray)
    assert out.shape == (20, 30, 3)
    assert np.array_equal(out[:, :, 0], out[:, :, 2])
    assert read_image(gray[:, :, None]).shape == (20, 30, 3)
    # Tiny rounding noise outside [0, 1] is clipped, not refused.
    noisy = np.full((16, 16, 3), 1.0 + 5e-7)
    assert read_image(noisy).max() == 1.0


def test_rgba_array_composited_on_white_with_warning():
    rgba = np.zeros((16, 16, 4), dtype=np.float32)
    rgba[..., 0] = 1.0          # red
    rgba[..., 3] = 0.25         # mostly transparent
    with pytest.warns(UserWarning, match="alpha channel; it was composited on white"):
        out = read_image(rgba)
    np.testing.assert_allclose(out[0, 0], [1.0, 0.75, 0.75], atol=1e-6)
    opaque = rgba.copy()
    opaque[..., 3] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(read_image(opaque)[0, 0], [1, 0, 0])


@pytest.mark.parametrize("array, message", [
    (np.zeros((0, 20, 3)), "image is empty (shape (0, 20, 3))"),
    (np.zeros((10, 20, 3)), "image is 20×10 pixels; both sides must be at least 16 pixels"),
    (np.zeros((3, 40, 50)), "image has shape (3, 40, 50), which looks channels-first (C×H×W)"),
    (np.zeros((40, 50, 2)), "image has 2 channels (shape (40, 50, 2)); expected 1 (gray), 3 (RGB) or 4 (RGBA)"),
    (np.zeros((40, 50, 5)), "image has 5 channels"),
    (np.zeros((2, 40, 50, 3)), "image has 4 dimensions (shape (2, 40, 50, 3))"),
    (np.zeros(40), "image has 1 dimensions"),
    (np.zeros((20, 20, 3), dtype=bool), "image has dtype bool; expected uint8, uint16 or float in [0, 1]"),
    (np.zeros((20, 20, 3), dtype=complex), "image has dtype complex128; expected uint8, uint16 or float"),
    (np.zeros((20, 20, 3), dtype=object), "image has dtype object"),
    (np.zeros((20, 20, 3), dtype=np.int32), "image has dtype int32; only uint8, uint16 and float in [0, 1] are accepted"),
    (np.full((20, 20, 3), 255.0), "image is a float image with values in [255, 255]; float images must lie in [0, 1]"),
    (np.full((20, 20, 3), -0.01), "values in [-0.01, -0.01]"),
])
def test_bad_arrays(array, message):
    _raises(message, read_image, array)


def test_nan_and_inf():
    a = np.zeros((20, 20, 3))
    a[1, 1, 1] = np.nan
    a[2, 2, 2] = np.inf
    _raises("image contains 2 NaN or infinite values", read_image, a)


def test_not_an_array():
    _raises("image must be a numpy array or a path, not list", read_image, [[0, 1]])


def test_size_limits(monkeypatch):
    _raises("neither side may exceed 16384 pixels", read_image, np.zeros((16, 16385), np.uint8))
    monkeypatch.setattr(images, "MAX_PIXELS", 1000)
    _raises("image is 40×30 = 1200 pixels; the limit is 1000 pixels", read_image,
            np.zeros((30, 40, 3), np.uint8))


# -- files ----------------------------------------------------------------------
def test_png_16bit_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    image = rng.random((24, 40, 3)).astype(np.float32)
    path = tmp_path / "deep.png"
    write_image(path, image, bits=16)
    with Image.open(path) as im:
        assert im.size == (40, 24)
    back = read_image(path)
    assert np.abs(back - image).max() <= 0.5 / 65535 + 1e-7
    write_image(path, image)          # 8 bits, overwriting
    assert np.abs(read_image(str(path)) - image).max() <= 0.5 / 255 + 1e-7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep.png"]   # no temp files left


@pytest.mark.parametrize("mode, dtype", [("RGB", np.uint8), ("RGBA", np.uint8), ("RGB", np.uint16)])
def test_colour_pngs_read_in_rgb_order_as_pillow_decodes_them(tmp_path, mode, dtype):
    import cv2
    rng = np.random.default_rng(7)
    top = np.iinfo(dtype).max
    pixels = rng.integers(0, top + 1, (21, 34, len(mode)), dtype=dtype)
    pixels[..., 3:] = top                # opaque: no compositing
    path = tmp_path / "c.png"
    # written by OpenCV (BGR order in its calls), read back against Pillow's decode
    order = cv2.COLOR_RGB2BGR if mode == "RGB" else cv2.COLOR_RGBA2BGRA
    cv2.imwrite(str(path), cv2.cvtColor(pixels, order))
    with Image.open(path) as im:
        expected = np.asarray(im) if dtype == np.uint8 else None
    if expected is None:                 # Pillow reads 16-bit colour PNGs as 8 bits
        expected = pixels
    out = read_image(path)
    assert out.flags.c_contiguous and out.shape == (21, 34, 3)
    assert np.array_equal(out, expected[..., :3].astype(np.float32) / np.float32(top))


def test_16bit_gray_png_and_float_tiff(tmp_path):
    import cv2
    gray = (np.arange(32 * 20).reshape(20, 32) * 100).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    out = read_image(tmp_path / "g.png")
    np.testing.assert_allclose(out[:, :, 1], gray / 65535.0, atol=1e-7)
    f = np.linspace(0, 1, 20 * 32, dtype=np.float32).reshape(20, 32)
    Image.fromarray(f, "F").save(tmp_path / "f.tif")
    np.testing.assert_allclose(read_image(tmp_path / "f.tif")[:, :, 0], f, atol=1e-7)


def test_exif_orientation_honoured(tmp_path):
    raw = np.zeros((24, 40, 3), dtype=np.uint8)
    raw[:, :20] = (255, 0, 0)            # left half red, stored unrotated
    im = Image.fromarray(raw)
    exif = im.getexif()
    exif[0x0112] = 6                     # "rotate 90° clockwise to display"
    path = tmp_path / "rotated.jpg"
    im.save(path, exif=exif.tobytes(), quality=95)
    out = read_image(path)
    assert out.shape == (40, 24, 3)
    with Image.open(path) as stored:
        expected = np.asarray(ImageOps.exif_transpose(stored)) / 255.0
    np.testing.assert_allclose(out, expected, atol=1e-6)
    assert out[2, 12, 0] > 0.9 and out[-3, 12, 0] < 0.2    # red now on top


def _png_chunks(data):
    """(type, whole chunk bytes) of a PNG file's chunks, in order."""
    chunks, at = [], 8
    while at < len(data):
        length = int.from_bytes(data[at:at + 4], "big")
        chunks.append((data[at + 4:at + 8], data[at:at + 12 + length]))
        at += 12 + length
    return chunks


@pytest.mark.parametrize("place", ["header", "after_pixels"])
def test_png_exif_orientation_before_or_after_the_pixels(tmp_path, place):
    raw = np.zeros((24, 40, 3), dtype=np.uint8)
    raw[:, :20] = (255, 0, 0)
    im = Image.fromarray(raw)
    exif = im.getexif()
    exif[0x0112] = 6
    path = tmp_path / "rotated.png"
    im.save(path, exif=exif.tobytes())
    data = path.read_bytes()
    chunks = _png_chunks(data)
    assert b"eXIf" in [kind for kind, _ in chunks]
    if place == "after_pixels":         # a late EXIF chunk (allowed by the PNG spec)
        late = [c for kind, c in chunks if kind == b"eXIf"]
        rest = [c for kind, c in chunks if kind not in (b"eXIf", b"IEND")]
        end = [c for kind, c in chunks if kind == b"IEND"]
        path.write_bytes(data[:8] + b"".join(rest + late + end))
        assert images._png_metadata_after_pixels(path) is True
    assert images.image_shape(path) == (40, 24)
    out = read_image(path)
    assert out.shape == (40, 24, 3)
    assert out[2, 12, 0] > 0.9 and out[-3, 12, 0] < 0.2


def test_plain_png_needs_no_metadata_walk_beyond_the_pixels(tmp_path):
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "p.png")
    assert images._png_metadata_after_pixels(tmp_path / "p.png") is False
    (tmp_path / "cut.png").write_bytes((tmp_path / "p.png").read_bytes()[:-12])  # no IEND
    assert images._png_metadata_after_pixels(tmp_path / "cut.png") is True


def test_rgba_png_composited(tmp_path):
    rgba = np.zeros((20, 20, 4), dtype=np.uint8)
    rgba[..., 2] = 255
    rgba[..., 3] = 0
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    with pytest.warns(UserWarning, match="composited on white"):
        out = read_image(tmp_path / "a.png")
    np.testing.assert_allclose(out, 1.0)


def test_unreadable_files(tmp_path):
    missing = tmp_path / "nope.png"
    _raises(f"image file {str(missing)!r} does not exist", read_image, missing)
    _raises(f"image path {str(tmp_path)!r} is not a file", read_image, tmp_path)
    text = tmp_path / "notes.png"
    text.write_text("hello, not a picture")
    _raises(f"{str(text)!r} is not a readable image (unknown or corrupt format)", read_image, text)
    good = tmp_path / "good.png"
    write_image(good, np.random.default_rng(2).random((64, 64, 3)))
    truncated = tmp_path / "cut.png"
    truncated.write_bytes(good.read_bytes()[:300])
    _raises(f"image file {str(truncated)!r} is truncated or corrupt", read_image, truncated)
    jpeg = tmp_path / "cut.jpg"
    Image.fromarray((np.random.default_rng(3).random((64, 64, 3)) * 255).astype(np.uint8)).save(jpeg)
    jpeg.write_bytes(jpeg.read_bytes()[:400])
    _raises("is truncated or corrupt", read_image, jpeg)
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(small)
    _raises("is 8×8 pixels; both sides must be at least 16 pixels", read_image, small)


def test_oversize_refused_from_header(tmp_path, monkeypatch):
    path = tmp_path / "wide.png"
    Image.fromarray(np.zeros((16, 16400), np.uint8)).save(path)

    def no_decode(*_):
        raise AssertionError("decoded an image that the header already rules out")

    monkeypatch.setattr(images, "_decode_cv2", no_decode)
    monkeypatch.setattr(images, "_decode_pillow", no_decode)
    _raises("is 16400×16 pixels; neither side may exceed 16384 pixels", read_image, path)


def test_write_image_errors_and_atomicity(tmp_path, monkeypatch):
    image = np.zeros((16, 16, 3), np.float32)
    _raises("write_image writes PNG files only", write_image, tmp_path / "x.jpg", image)
    _raises("bits must be 8 or 16, not 12", write_image, tmp_path / "x.png", image, bits=12)
    _raises("folder", write_image, tmp_path / "missing" / "x.png", image)
    _raises("image to write is a float image with values in [2, 2]", write_image,
            tmp_path / "x.png", image + 2)
    target = tmp_path / "keep.png"
    write_image(target, image)
    before = target.read_bytes()

    def failing_replace(*_):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    _raises("cannot write", write_image, target, image + 0.5)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.png"]


# -- label maps --------------------------------------------------------------------
def test_label_map_resize_and_validation(tmp_path):
    labels = np.zeros((32, 32), np.uint8)
    labels[8:24, 8:24] = 1
    labels[12:14, 12:14] = 4
    got = read_label_map(labels, (64, 64, 3))
    assert got.shape == (64, 64) and got.dtype == np.uint8
    assert np.array_equal(got[::2, ::2], labels)
    palette = Image.fromarray(labels, "P")
    palette.putpalette([v for i in range(256) for v in (i * 7 % 256, i * 3 % 256, i)])
    palette.save(tmp_path / "p.png")
    assert np.array_equal(read_label_map(tmp_path / "p.png", (32, 32)), labels)
    _raises("label map holds label 22; CelebAMask-HQ ids are 0–18", read_label_map,
            labels + 18, (32, 32))
    _raises("label map holds non-integer values", read_label_map, labels + 0.5, (32, 32))
    assert read_label_map(labels.astype(np.float32), (32, 32)).max() == 4
    _raises("label map holds negative values", read_label_map, labels.astype(int) - 1, (32, 32))
    _raises("label map has dtype bool", read_label_map, labels > 0, (32, 32))
    _raises("label map is a colour image", read_label_map,
            np.random.default_rng(0).integers(0, 18, (32, 32, 3)), (32, 32))
    _raises("shape must be (H, W)", read_label_map, labels, 5)


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data (development data) is absent")
def test_shared_label_map_and_portrait():
    image = read_image(DATA / "portraits" / "celebahq_sample_0.jpg")
    assert image.shape == (1024, 1024, 3)
    labels = read_label_map(DATA / "parsing" / "celebahq_sample_0_gt.png", image.shape)
    assert labels.shape == (1024, 1024) and labels.max() <= 18
    assert (labels == 1).mean() > 0.05
