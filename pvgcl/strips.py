"""Row-strip evaluation of per-pixel image chains (cache blocking).

A chain of OpenCV or numpy operations over a whole megapixel image streams
every intermediate through main memory (12 MB per H×W×3 float32 array).  On
horizontal strips of :data:`STRIP_ROWS` rows the intermediates stay in the
core's cache: ``curves.sides.gradient_magnitude`` (two Sobels, products, a
sum, a root) takes 5 ms instead of 16 at 1024², and less memory traffic
matters more when two batch workers share the memory bus.

The results are the same, bit for bit, for per-pixel operations and for
filters given ``halo`` rows of real neighbours on each side (their own
border rule then applies only at the image's top and bottom rows); not for
reductions over the image (sums, means, medians).
"""
from __future__ import annotations

import numpy as np

#: Rows per strip: a 1024-wide H×W×3 float32 strip is 768 KiB.
STRIP_ROWS = 64


def by_strips(fn, arrays, halo: int = 0, rows: int = STRIP_ROWS) -> np.ndarray:
    """``fn(*arrays)`` evaluated on horizontal strips and stacked.

    Parameters
    ----------
    fn : callable
        Takes the arrays' row ranges (each with up to ``halo`` extra rows
        above and below) and returns an array whose first axis is those rows.
    arrays : sequence of (H, ...) arrays
        Arrays of the same height ``H``.
    halo : int
        Neighbour rows ``fn`` reads on each side of an output row (1 for a
        3×3 filter).
    rows : int
        Output rows per strip.

    Returns
    -------
    (H, ...) ndarray
        What ``fn`` of the whole arrays returns, for the per-pixel and
        filter chains described in the module docstring.
    """
    height = arrays[0].shape[0]
    out = None
    for top in range(0, height, rows):
        bottom = min(height, top + rows)
        start, stop = max(0, top - halo), min(height, bottom + halo)
        part = fn(*(a[start:stop] for a in arrays))
        if out is None:
            out = np.empty((height,) + part.shape[1:], part.dtype)
        out[top:bottom] = part[top - start:bottom - start]
    return out
