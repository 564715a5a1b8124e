"""Input checks of the metrics: H×W×3 uint8 or float [0, 1] images, masks, ppd.

They live in :mod:`pvgcl._validate`, the one place for pvgcl's checks; the
messages are part of the tested interface.
"""
from .._validate import as_mask, as_pair, as_ppd, as_rgb

__all__ = ["as_rgb", "as_pair", "as_mask", "as_ppd"]
