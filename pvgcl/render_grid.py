"""The render grid: its size at a scale, and PVG coordinates on it."""
from __future__ import annotations

import numpy as np

from ._validate import MAX_COORDINATE, MAX_PIXELS, MAX_SIDE, as_number
from .errors import InputError

#: cv2.fillPoly fractional bits for sub-pixel polygon vertices.
POLY_SHIFT = 4
#: Largest render coordinate a polygon vertex may have (int32 fixed point).
MAX_RENDER_COORDINATE = float(2 ** (31 - POLY_SHIFT - 1))


def scaled_shape(pvg, scale: float):
    """``(height, width)`` of a render at ``scale``."""
    scale = as_number(scale, "scale", 0.0, low_open=True)
    if max(pvg.height, pvg.width) * scale > MAX_SIDE + 1:     # before rounding overflows
        raise InputError(f"a render at scale {scale:g} would be over {MAX_SIDE} px a side, "
                         "the size limit")
    h, w = max(1, round(pvg.height * scale)), max(1, round(pvg.width * scale))
    if h > MAX_SIDE or w > MAX_SIDE or h * w > MAX_PIXELS:
        raise InputError(f"a render at scale {scale:g} would be {w}×{h}, over the size limit")
    if scale * MAX_COORDINATE > MAX_RENDER_COORDINATE:
        # only small PVGs render this large; their regions' vertices must still
        # fit the fixed-point polygon fill at this scale
        outlines = [a for r in pvg.regions for a in (r.polygon, *r.holes, *(
            () if r.origin is None else (r.origin["polygon"], *r.origin["holes"])))]
        reach = max((float(np.abs(a).max()) for a in outlines), default=0.0)
        if (reach + 1.0) * scale > MAX_RENDER_COORDINATE:
            raise InputError(f"at scale {scale:g} the regions' vertices (up to {reach:g} px) "
                             "leave the coordinate range of a render")
    return h, w


def to_render_coords(points, scale: float) -> np.ndarray:
    """Map PVG pixel coordinates to those of a render at ``scale``."""
    return (np.asarray(points, dtype=np.float64) + 0.5) * scale - 0.5
