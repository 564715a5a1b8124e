"""Image quality metrics: FLIP (OpenCL), IS-FLIP, IS-FLIP-ct, SSIM and
colour-histogram distances.

All metrics take H×W×3 sRGB images, ``uint8`` or float in [0, 1], and an
optional boolean ``mask=`` (H×W) that restricts the mean to a region.
Malformed inputs raise :class:`pvgcl.errors.InputError`.

=================  ==========================================================
``flip``           FLIP (LDR) map and mean, NVIDIA's algorithm on OpenCL
``flip_batch``     FLIP for many pairs, one device set-up per size
``FlipScorer``     reusable device state for one image size and ppd
``is_flip``        IS-FLIP, Eq. 9 of the paper
``is_flip_ct``     IS-FLIP-ct for colour transfer, Eq. 10
``ssim``           SSIM map and mean (scikit-image's Gaussian-window SSIM)
``kl_divergence``  KL divergence of HistoGAN RGB-uv histograms
``hellinger``      Hellinger distance of HistoGAN RGB-uv histograms
=================  ==========================================================
"""
from ._flip import DEFAULT_PPD, FlipScorer, flip, flip_batch, ppd_from_viewing
from ._ssim import ssim
from .colormap import apply_magma, magma_lut
from .histogram import hellinger, kl_divergence, rgbuv_histogram
from .isflip import illumination_difference, is_flip, is_flip_ct, match_histograms

__all__ = ["DEFAULT_PPD", "FlipScorer", "flip", "flip_batch", "ppd_from_viewing", "is_flip",
           "is_flip_ct", "illumination_difference", "match_histograms", "ssim",
           "kl_divergence", "hellinger", "rgbuv_histogram", "apply_magma", "magma_lut"]
