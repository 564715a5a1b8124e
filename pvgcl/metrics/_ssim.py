"""SSIM (Wang et al. 2004) with Gaussian weights, on the host.

Settings — the ones Wang et al. recommend, and equal to
``skimage.metrics.structural_similarity(a, b, channel_axis=-1, data_range=1,
gaussian_weights=True, sigma=1.5, use_sample_covariance=False)`` on float64
copies of the [0, 1] images:

- per channel, local statistics with an isotropic Gaussian window, σ = 1.5
  pixels, truncated at 3.5 σ (radius 5, an 11×11 window), borders mirrored
  (``scipy.ndimage`` ``mode="reflect"``: ``d c b a | a b c d | d c b a``);
- population (not sample) covariances;
- C1 = (0.01·L)², C2 = (0.03·L)², dynamic range L = 1;
- the mean is over the pixels at least 5 from every border (scikit-image's
  crop), averaged over the three channels.

The computation is a handful of separable filters, so it stays in
numpy/scipy (float64) rather than OpenCL.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .validate import as_mask, as_pair

__all__ = ["ssim", "SSIM_SIGMA", "SSIM_TRUNCATE", "SSIM_K1", "SSIM_K2"]

SSIM_SIGMA = 1.5
SSIM_TRUNCATE = 3.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03
DATA_RANGE = 1.0
RADIUS = int(SSIM_TRUNCATE * SSIM_SIGMA + 0.5)     # 5: an 11×11 window


def _local_mean(channel: np.ndarray) -> np.ndarray:
    from scipy.ndimage import gaussian_filter
    return gaussian_filter(channel, SSIM_SIGMA, mode="reflect", truncate=SSIM_TRUNCATE)


def ssim(a, b, mask=None):
    """Structural similarity between two RGB images.

    Parameters
    ----------
    a, b : array_like, shape (H, W, 3)
        sRGB images, ``uint8`` (divided by 255) or float in [0, 1]; both
        sides at least 11 pixels.
    mask : array_like of bool, shape (H, W), optional
        Restricts the mean to a region (intersected with the interior that
        excludes the 5-pixel border).

    Returns
    -------
    ssim_map : ndarray, shape (H, W), float32
        Per-pixel SSIM averaged over the channels (1: identical; the border
        values are computed from mirrored data).
    mean : float
        The mean SSIM (scikit-image's value when ``mask`` is None).
    """
    a, b = as_pair(a, b, ("a", "b"))
    height, width = a.shape[:2]
    if min(height, width) < 2 * RADIUS + 1:
        raise InputError(f"ssim needs images of at least {2 * RADIUS + 1}×{2 * RADIUS + 1} "
                         f"pixels, got {height}×{width}")
    mask = as_mask(mask, a.shape)
    c1 = (SSIM_K1 * DATA_RANGE) ** 2
    c2 = (SSIM_K2 * DATA_RANGE) ** 2
    interior = (slice(RADIUS, height - RADIUS), slice(RADIUS, width - RADIUS))
    if mask is not None:
        region = np.zeros((height, width), bool)
        region[interior] = True
        region &= mask
        if not region.any():
            raise InputError(f"mask selects no pixels at least {RADIUS} pixels from the border")

    maps, means = [], []
    for c in range(3):
        x = a[..., c].astype(np.float64)
        y = b[..., c].astype(np.float64)
        ux, uy = _local_mean(x), _local_mean(y)
        vx = _local_mean(x * x) - ux * ux
        vy = _local_mean(y * y) - uy * uy
        vxy = _local_mean(x * y) - ux * uy
        s = ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
        maps.append(s)
        means.append(s[interior].mean(dtype=np.float64) if mask is None
                     else s[region].mean(dtype=np.float64))
    ssim_map = (sum(maps) / 3.0).astype(np.float32)
    return ssim_map, float(np.mean(means))
