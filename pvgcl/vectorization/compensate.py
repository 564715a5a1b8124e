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

import cv2
import numpy as np

from ..channels import repeat_plane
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
    return _strength(*_inputs(image, retouched, highlight))


def _strength(image, retouched, h) -> float:
    """ε of validated float32 inputs (``h`` is H×W×1 or H×W×3).

    The per-pixel products stay float32 (they are exact to float32 rounding);
    the two sums over all pixels are float64 dot products.  With an
    achromatic ``h`` the channels are summed first: ``Σ_c D_c·h³``.
    """
    if h.shape[2] == 1:
        hp = h[:, :, 0]
        h2 = (hp * hp).ravel()
        denominator = 3.0 * float(np.dot(h2.astype(np.float64), h2))
        if denominator == 0.0:
            return 0.0
        residual = cv2.transform(image - retouched, np.ones((1, 3), np.float32))
        numerator = float(np.dot((h2 * hp.ravel()).astype(np.float64), residual.ravel()))
        return numerator / denominator
    h2 = (h * h).ravel()
    denominator = float(np.dot(h2.astype(np.float64), h2))
    if denominator == 0.0:
        return 0.0
    residual = (image - retouched).ravel()
    numerator = float(np.dot((h2 * h.ravel()).astype(np.float64), residual))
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
    return _compensated(*_inputs(image, retouched, highlight))


def _compensated(image, retouched, h):
    """:func:`highlight_compensated` of validated float32 inputs (``h`` H×W×1 or H×W×3)."""
    eps = _strength(image, retouched, h)
    out = np.multiply(h, np.float32(eps))
    if out.shape[2] == 1:   # OpenCV's add of the repeated plane: numpy's broadcast is slower
        out = repeat_plane(out[:, :, 0])
    out = cv2.add(retouched, out)
    return np.clip(out, 0.0, 1.0, out=out), eps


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
