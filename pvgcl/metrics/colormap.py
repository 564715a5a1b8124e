"""The magma colour map for error maps, without matplotlib.

``magma_lut()`` builds the 256-entry table by linear interpolation between 52
knots (every 5th entry, 0, 5, …, 255).  The knots were sampled (4 decimals)
from the colour-mapped output of NVIDIA's ``flip_evaluator``
(``applyMagma=True``) on synthetic pairs with known error values; the
interpolated table is within 0.7/255 of that output, i.e. at most one 8-bit
level off.  Like FLIP, a value ``e`` in [0, 1] takes entry ``⌊255·e + 0.5⌋``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["magma_lut", "apply_magma"]

#: sRGB colours of entries 0, 5, 10, …, 255 of magma.
_MAGMA_KNOTS = np.array([
    (0.0015, 0.0005, 0.0139), (0.0076, 0.0064, 0.0450), (0.0188, 0.0160, 0.0846), (0.0355, 0.0284, 0.1252),
    (0.0566, 0.0422, 0.1674), (0.0788, 0.0542, 0.2117), (0.1028, 0.0630, 0.2579), (0.1294, 0.0679, 0.3054),
    (0.1590, 0.0684, 0.3527), (0.1915, 0.0648, 0.3962), (0.2253, 0.0604, 0.4317), (0.2589, 0.0597, 0.4577),
    (0.2914, 0.0646, 0.4755), (0.3229, 0.0738, 0.4874), (0.3538, 0.0854, 0.4955), (0.3843, 0.0979, 0.5010),
    (0.4147, 0.1104, 0.5047), (0.4452, 0.1227, 0.5069), (0.4758, 0.1346, 0.5079), (0.5066, 0.1460, 0.5078),
    (0.5378, 0.1569, 0.5066), (0.5692, 0.1675, 0.5041), (0.6009, 0.1777, 0.5004), (0.6328, 0.1879, 0.4953),
    (0.6649, 0.1981, 0.4888), (0.6971, 0.2085, 0.4808), (0.7292, 0.2194, 0.4713), (0.7611, 0.2312, 0.4602),
    (0.7924, 0.2442, 0.4475), (0.8229, 0.2590, 0.4336), (0.8521, 0.2761, 0.4186), (0.8795, 0.2961, 0.4031),
    (0.9043, 0.3196, 0.3881), (0.9259, 0.3468, 0.3750), (0.9440, 0.3776, 0.3651), (0.9585, 0.4113, 0.3600),
    (0.9697, 0.4469, 0.3603), (0.9782, 0.4836, 0.3660), (0.9846, 0.5207, 0.3767), (0.9894, 0.5579, 0.3917),
    (0.9928, 0.5949, 0.4103), (0.9951, 0.6317, 0.4320), (0.9966, 0.6683, 0.4562), (0.9973, 0.7046, 0.4826),
    (0.9973, 0.7408, 0.5110), (0.9967, 0.7768, 0.5410), (0.9957, 0.8127, 0.5726), (0.9942, 0.8485, 0.6057),
    (0.9924, 0.8843, 0.6401), (0.9906, 0.9200, 0.6757), (0.9887, 0.9557, 0.7122), (0.9871, 0.9914, 0.7495),
], dtype=np.float64)

_LUT = None


def magma_lut() -> np.ndarray:
    """The 256×3 magma table, float32 sRGB in [0, 1] (a fresh copy)."""
    global _LUT
    if _LUT is None:
        knots = np.arange(0, 256, 5)
        entries = np.arange(256)
        _LUT = np.stack([np.interp(entries, knots, _MAGMA_KNOTS[:, c]) for c in range(3)],
                        axis=1).astype(np.float32)
    return _LUT.copy()


def apply_magma(values) -> np.ndarray:
    """Colour an error map with magma.

    Parameters
    ----------
    values : array_like, shape (H, W)
        Errors; clipped to [0, 1] (NaN counts as 0).

    Returns
    -------
    ndarray, shape (H, W, 3), float32 sRGB in [0, 1]
    """
    v = np.nan_to_num(np.asarray(values, dtype=np.float32), nan=0.0)
    index = np.floor(np.clip(v, 0.0, 1.0) * np.float32(255.0) + np.float32(0.5)).astype(np.intp)
    return magma_lut()[index]
