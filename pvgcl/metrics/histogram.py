"""Colour-histogram distances: KL divergence and Hellinger distance between
RGB-uv histograms, as in HistoGAN (Afifi, Brubaker & Brown, CVPR 2021).

The RGB-uv histogram of an image (HistoGAN's "histogram block")::

    for each pixel x and each channel c in (R, G, B), with (c1, c2) the
    other two in the order (G, B), (R, B), (R, G):
        u = log(I_c + ε) − log(I_c1 + ε)
        v = log(I_c + ε) − log(I_c2 + ε)
        weight  w = sqrt(R² + G² + B² + ε)            (intensity weighting)
    H[c, i, j] = Σ_x  w(x) · k(u(x) − t_i) · k(v(x) − t_j)
    k(d)       = 1 / (1 + d² / τ²)                      (inverse quadratic)
    t_i        = 64 bin centres, evenly spaced on [−3, 3] (both ends included)
    H          = H / (Σ H + ε)                          (normalised over all 3·64·64)

with ε = 1e-6 and τ = 0.02, HistoGAN's values.  Like HistoGAN's block, the
image is first resampled to 150×150 (bilinear, no antialiasing: OpenCV's
``INTER_LINEAR``, the same sampling as PyTorch's ``interpolate(...,
mode="bilinear", align_corners=False)``); ``size=None`` keeps the full
resolution instead (exact, slower).  A mask is resampled with nearest
neighbours and only its pixels contribute.

Distances between histograms ``P = H(a)`` and ``Q = H(b)``::

    KL(P ‖ Q)    = Σ P · (log(P + δ) − log(Q + δ)),   δ = 1e-10
    Hellinger    = sqrt(Σ (√P − √Q)²) / √2             ∈ [0, 1]

``a`` is the reference (the distribution expected), ``b`` the test.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .validate import as_mask, as_rgb

__all__ = ["BINS", "rgbuv_histogram", "kl_divergence", "hellinger", "histogram_kl",
           "histogram_hellinger"]

BINS = 64                 # bins per chroma axis
BOUNDARY = 3.0            # bin centres span [−BOUNDARY, BOUNDARY]
TAU = 0.02                # width of the inverse-quadratic kernel
EPS = 1e-6                # HistoGAN's epsilon (logs, weight, normalisation)
KL_EPS = 1e-10            # keeps log finite where a bin is (numerically) empty
SIZE = 150                # HistoGAN's resampled input size
_CHUNK = 1 << 15          # samples per matrix product
_OTHER = ((1, 2), (0, 2), (0, 1))   # (c1, c2) for c = R, G, B


def _samples(image: np.ndarray, mask):
    """Distinct colours of the (masked) pixels with their multiplicities.

    Grouping equal colours first changes nothing in the sums and makes 8-bit
    images (a few 10⁴ distinct colours) cheap."""
    pixels = image.reshape(-1, 3) if mask is None else image[mask]
    codes = np.rint(pixels * np.float32(255.0))
    if np.array_equal(codes / np.float32(255.0), pixels):
        packed = (codes[:, 0].astype(np.int64) << 16) | (codes[:, 1].astype(np.int64) << 8) \
            | codes[:, 2].astype(np.int64)
        values, counts = np.unique(packed, return_counts=True)
        colours = np.stack([(values >> 16) & 255, (values >> 8) & 255, values & 255], axis=1)
        return (colours.astype(np.float32) / np.float32(255.0)).astype(np.float64), \
            counts.astype(np.float64)
    return pixels.astype(np.float64), np.ones(len(pixels))


def rgbuv_histogram(image, mask=None, bins: int = BINS, size: int | None = SIZE) -> np.ndarray:
    """HistoGAN's RGB-uv histogram of an image.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        sRGB, ``uint8`` or float in [0, 1].
    mask : array_like of bool, shape (H, W), optional
        Only these pixels contribute.
    bins : int
        Bins per axis (64 in HistoGAN).
    size : int or None
        Resample to ``size×size`` first (default 150, as HistoGAN); None:
        use every pixel.

    Returns
    -------
    ndarray, shape (3, bins, bins), float64
        Non-negative, summing to 1 (up to ε).
    """
    image = as_rgb(image, "image")
    mask = as_mask(mask, image.shape)
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 2:
        raise InputError(f"bins must be an integer ≥ 2, got {bins!r}")
    if size is not None:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise InputError(f"size must be a positive integer or None, got {size!r}")
        import cv2
        dsize = (int(size), int(size))
        image = np.clip(cv2.resize(image, dsize, interpolation=cv2.INTER_LINEAR), 0.0, 1.0)
        if mask is not None:
            mask = cv2.resize(mask.astype(np.uint8), dsize, interpolation=cv2.INTER_NEAREST) > 0
            if not mask.any():
                raise InputError(f"mask selects no pixels once resampled to {size}×{size}")
    colours, counts = _samples(image, mask)
    centres = np.linspace(-BOUNDARY, BOUNDARY, int(bins))
    logs = np.log(colours + EPS)
    weight = np.sqrt((colours * colours).sum(axis=1) + EPS) * counts
    hist = np.zeros((3, int(bins), int(bins)))
    for start in range(0, len(colours), _CHUNK):
        part = slice(start, start + _CHUNK)
        for c, (c1, c2) in enumerate(_OTHER):
            ku = _kernel(logs[part, c] - logs[part, c1], centres)
            kv = _kernel(logs[part, c] - logs[part, c2], centres)
            ku *= weight[part, None]
            hist[c] += np.dot(ku.T, kv)                      # float64 throughout
    return hist / (hist.sum() + EPS)


def _kernel(values: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """1 / (1 + ((value − centre) / τ)²) for every sample × bin (in place)."""
    d = np.subtract.outer(values, centres)
    d /= TAU
    np.square(d, out=d)
    d += 1.0
    return np.reciprocal(d, out=d)


def _histograms(a, b, mask, bins, size):
    return (rgbuv_histogram(a, mask=mask, bins=bins, size=size),
            rgbuv_histogram(b, mask=mask, bins=bins, size=size))


def histogram_kl(p: np.ndarray, q: np.ndarray) -> float:
    """KL(P ‖ Q) of two normalised histograms (see the module notes)."""
    return float(np.sum(p * (np.log(p + KL_EPS) - np.log(q + KL_EPS))))


def histogram_hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance of two normalised histograms, in [0, 1]."""
    return float(np.sqrt(np.sum((np.sqrt(p) - np.sqrt(q)) ** 2)) / np.sqrt(2.0))


def kl_divergence(a, b, mask=None, bins: int = BINS, size: int | None = SIZE) -> float:
    """KL(H(a) ‖ H(b)) between RGB-uv histograms (0 for equal histograms).

    Parameters
    ----------
    a : array_like, shape (H, W, 3)
        Reference image.
    b : array_like, shape (H', W', 3)
        Test image (any size without a mask; the mask applies to both).
    mask, bins, size
        As for :func:`rgbuv_histogram`.

    Returns
    -------
    float
        ≥ 0 (natural logarithm, nats).
    """
    return histogram_kl(*_histograms(a, b, mask, bins, size))


def hellinger(a, b, mask=None, bins: int = BINS, size: int | None = SIZE) -> float:
    """Hellinger distance between RGB-uv histograms, in [0, 1].

    Parameters as for :func:`kl_divergence`.
    """
    return histogram_hellinger(*_histograms(a, b, mask, bins, size))
