"""Stage 3 of the vectorizer: the highlight-compensated retouched image.

The retouched image ``I_r`` has its shine removed; the paper (Section 4,
Eq. 6) puts the highlights back with one strength ``ε``::

    I_rh = I_r + ε·I_h,   ε = argmin_ε ‖(I − I_r − ε·I_h) ⊙ I_h‖²

The residual is weighted by ``I_h`` itself, so ε is fitted where highlights
are strong and pixels without highlights do not vote.  Setting the derivative
to zero gives the closed form ``ε = Σ D·h³ / Σ h⁴`` with ``D = I − I_r`` and
``h = I_h`` broadcast over the channels.

One scalar ε for all three channels: the equation writes a scalar, and
``I_h`` is achromatic (white illumination), so per-channel strengths would
tint the highlights.  ε is not constrained; with no highlights at all
(``Σ h⁴ = 0``) it is 0.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..io.images import read_image


def fit_highlight_strength(image, retouched, highlight) -> float:
    """The least-squares ``ε`` of Eq. 6 (float64 accumulation).

    Parameters
    ----------
    image, retouched : numpy.ndarray
        ``I`` and ``I_r``, ``H×W×3`` in [0, 1].
    highlight : numpy.ndarray
        ``I_h``, ``H×W`` (or ``H×W×1``/``H×W×3``) in [0, 1].

    Returns
    -------
    float
    """
    image, retouched, h = _inputs(image, retouched, highlight)
    h = h.astype(np.float64)
    h2 = h * h
    denominator = float(np.sum(h2 * h2)) * (3 if h.shape[2] == 1 else 1)
    if denominator == 0.0:
        return 0.0
    residual = image.astype(np.float64) - retouched
    numerator = float(np.sum(residual * (h2 * h)))
    return numerator / denominator


def highlight_compensated(image, retouched, highlight):
    """Highlight-compensated retouched image ``I_rh`` of Eq. 6.

    Parameters
    ----------
    image : numpy.ndarray
        Input portrait ``I``, ``H×W×3`` in [0, 1].
    retouched : numpy.ndarray
        Retouched image ``I_r`` (same shape).
    highlight : numpy.ndarray
        Highlight image ``I_h`` from :func:`pvgcl.illumination.highlights`,
        ``H×W`` in [0, 1].

    Returns
    -------
    I_rh : numpy.ndarray
        ``clip(I_r + ε·I_h, 0, 1)``, ``H×W×3`` float32.
    eps : float
        The fitted strength ``ε``.

    Raises
    ------
    InputError
        If the shapes disagree or an input is not a valid image.
    """
    eps = fit_highlight_strength(image, retouched, highlight)
    _, retouched, h = _inputs(image, retouched, highlight)
    out = retouched + np.float32(eps) * h
    return np.clip(out, 0.0, 1.0).astype(np.float32, copy=False), eps


def _inputs(image, retouched, highlight):
    image = read_image(image)
    retouched = read_image(retouched)
    if retouched.shape != image.shape:
        raise InputError(f"retouched image has shape {retouched.shape}, the input "
                         f"{image.shape}; they must match")
    h = np.asarray(highlight)
    if h.dtype.kind != "f" or not np.isfinite(h).all():
        raise InputError("highlight image must be a finite float array")
    if h.ndim == 2:
        h = h[:, :, None]
    if h.ndim != 3 or h.shape[:2] != image.shape[:2] or h.shape[2] not in (1, 3):
        raise InputError(f"highlight image has shape {np.shape(highlight)}; expected "
                         f"{image.shape[:2]} (H×W)")
    return image, retouched, h.astype(np.float32, copy=False)
