"""Illumination-sensitive FLIP (IS-FLIP) and its colour-transfer variant.

From the paper ("Illumination-Sensitive Image Quality Metrics", Eqs. 9, 10)::

    δE_i(I, J)  = (|I_h − J_h| + |I_s − J_s|) / 2
    δE_I        = δE_i ^ (1 − δE_F(I, J))                          (Eq. 9)
    δE_I^ct     = δE_i(I, J) ^ (1 − δE_F(M(I, R), J))              (Eq. 10)

``I_h`` is the Shen & Zheng (2013) specular highlight of ``I`` and ``I_s``
the highlight of ``1 − I`` (:func:`pvgcl.illumination.highlights` and
:func:`pvgcl.illumination.shadows`, the same code the vectorizer uses);
``δE_F`` is the FLIP map (:func:`pvgcl.metrics.flip`); ``M(I, R)`` is
histogram matching of ``I`` to ``R`` (:func:`match_histograms`).

Our reading of Eq. 10: only the FLIP term changes for colour transfer — it
compares the result ``J`` with the baseline transfer ``M(I, R)`` (``M(I, R)``
plays FLIP's reference) — while the illumination term still compares the
input ``I`` with the result ``J``, so a transfer that keeps the input's
highlights and shadows scores low.  All maps are per pixel, float32.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._flip import DEFAULT_PPD, flip
from .validate import as_mask, as_pair, as_ppd, as_rgb

__all__ = ["illumination_difference", "is_flip", "is_flip_ct", "match_histograms"]


def _masked_mean(values: np.ndarray, mask) -> float:
    if mask is None:
        return float(values.mean(dtype=np.float64))
    return float(values[mask].mean(dtype=np.float64))


def illumination_difference(first, second) -> np.ndarray:
    """δE_i: mean absolute difference of the highlight and shadow images.

    Parameters
    ----------
    first, second : array_like, shape (H, W, 3)
        sRGB images, ``uint8`` or float in [0, 1].

    Returns
    -------
    ndarray, shape (H, W), float32 in [0, 1]
        ``(|I_h − J_h| + |I_s − J_s|) / 2``.
    """
    from ..illumination import highlights, shadows   # shared with the vectorizer

    first, second = as_pair(first, second, ("first", "second"))
    dh = np.abs(highlights(first) - highlights(second))
    ds = np.abs(shadows(first) - shadows(second))
    return ((dh + ds) * np.float32(0.5)).astype(np.float32)


def _combine(delta_i: np.ndarray, flip_map: np.ndarray) -> np.ndarray:
    # δE_i ** (1 − δE_F); 0 ** 0 = 1 as in pow() (and in FLIP's own combination).
    return np.power(delta_i, np.float32(1.0) - flip_map).astype(np.float32)


def is_flip(reference, test, ppd: float = DEFAULT_PPD, mask=None, device=None):
    """IS-FLIP (Eq. 9) between a reference and a test image.

    Parameters
    ----------
    reference, test : array_like, shape (H, W, 3)
        sRGB images, ``uint8`` or float in [0, 1].
    ppd : float
        Pixels per degree for the FLIP term.
    mask : array_like of bool, shape (H, W), optional
        Restricts the mean to a region.
    device : optional
        OpenCL device for the FLIP term.

    Returns
    -------
    error_map : ndarray, shape (H, W), float32 in [0, 1]
    mean : float
    """
    reference, test = as_pair(reference, test)
    mask = as_mask(mask, reference.shape)
    ppd = as_ppd(ppd)
    flip_map, _ = flip(reference, test, ppd=ppd, device=device)
    delta_i = illumination_difference(reference, test)
    error_map = _combine(delta_i, flip_map)
    return error_map, _masked_mean(error_map, mask)


def is_flip_ct(input, result, reference, ppd: float = DEFAULT_PPD, mask=None, device=None,
               reference_mask=None):
    """IS-FLIP-ct (Eq. 10) for a colour transfer of ``input`` towards ``reference``.

    Parameters
    ----------
    input : array_like, shape (H, W, 3)
        The image before colour transfer (``I``).
    result : array_like, shape (H, W, 3)
        The transferred image (``J``), same size as ``input``.
    reference : array_like, shape (H', W', 3)
        The colour reference (``R``); any size.
    ppd, mask, device
        As for :func:`is_flip`.
    reference_mask : array_like of bool, shape (H', W'), optional
        With ``mask``: region-to-region matching, ``M`` maps the histogram
        of ``input`` inside ``mask`` onto that of ``reference`` inside
        ``reference_mask`` (the face onto the face, for Table 2's
        face-region scores); outside ``mask``, ``M`` is ``input``.

    Returns
    -------
    error_map : ndarray, shape (H, W), float32 in [0, 1]
        ``δE_i(I, J) ** (1 − δE_F(M(I, R), J))``.
    mean : float
    """
    source, result = as_pair(input, result, ("input", "result"))
    colour_reference = as_rgb(reference, "reference")
    mask = as_mask(mask, source.shape)
    ppd = as_ppd(ppd)
    if reference_mask is not None:
        if mask is None:
            raise InputError("reference_mask needs mask (the input's matching region)")
        reference_mask = as_mask(reference_mask, colour_reference.shape, "reference_mask")
        matched = source.copy()
        matched[mask] = match_histograms(source[mask][None], colour_reference[reference_mask][None])[0]
    else:
        matched = match_histograms(source, colour_reference)
    flip_map, _ = flip(matched, result, ppd=ppd, device=device)
    delta_i = illumination_difference(source, result)
    error_map = _combine(delta_i, flip_map)
    return error_map, _masked_mean(error_map, mask)


# ---------------------------------------------------------------------------
# Histogram matching M(I, R)
# ---------------------------------------------------------------------------

def _value_counts(channel: np.ndarray):
    """Sorted distinct values of a float32 channel, their counts, and each
    sample's index into them.  Images that came from 8 bits (every value
    exactly k/255 in float32) take a counting path; the result is the same."""
    levels = np.arange(256, dtype=np.float32) / np.float32(255.0)
    codes = np.rint(channel * np.float32(255.0)).astype(np.intp)
    if codes.min() >= 0 and codes.max() <= 255 and np.array_equal(levels[codes], channel):
        counts = np.bincount(codes, minlength=256)
        present = np.flatnonzero(counts)
        index_of = np.zeros(256, np.intp)
        index_of[present] = np.arange(present.size)
        return levels[present], counts[present], index_of[codes]
    values, inverse, counts = np.unique(channel, return_inverse=True, return_counts=True)
    return values, counts, inverse.reshape(-1)


def match_histograms(image, reference) -> np.ndarray:
    """Histogram matching ``M(I, R)``, channel by channel.

    Each channel's empirical CDF is mapped onto the reference channel's: a
    distinct input value whose cumulative share is ``q`` becomes the
    reference value at quantile ``q``, linearly interpolated between the
    reference's distinct values (clamped at both ends).  The result equals
    ``skimage.exposure.match_histograms(image, reference, channel_axis=-1)``
    on the float32 images in [0, 1] (for ``uint8`` inputs scikit-image would
    work on the integers and truncate the output to integers; we match the
    [0, 1] images instead).

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
    reference : array_like, shape (H', W', 3)

    Returns
    -------
    ndarray, shape (H, W, 3), float32 in [0, 1]
    """
    image = as_rgb(image, "image")
    reference = as_rgb(reference, "reference")
    out = np.empty(image.shape, np.float32)
    for c in range(3):
        source = image[..., c].reshape(-1)
        template = reference[..., c].reshape(-1)
        _, src_counts, src_index = _value_counts(source)
        tmpl_values, tmpl_counts, _ = _value_counts(template)
        src_quantiles = np.cumsum(src_counts) / source.size
        tmpl_quantiles = np.cumsum(tmpl_counts) / template.size
        mapped = np.interp(src_quantiles, tmpl_quantiles, tmpl_values.astype(np.float64))
        out[..., c] = mapped[src_index].reshape(image.shape[:2])
    if not np.all(np.isfinite(out)):  # pragma: no cover - defensive
        raise InputError("histogram matching produced non-finite values")
    return out
