"""The CPU reference path: the exact sparse system and its direct solve.

:func:`build_system` is the one assembly of the discrete problem; the
reference solve, the tests and the benchmark's peers (SuperLU, pyamg) all use
it, so every solver is compared on the identical system.

The discrete problem, per channel, on an H×W grid:

- free pixel ``p`` (``mask[p]`` False):
  ``sum(u[q] for q inside 4-neighbours of p) - deg(p)·u[p] = f[p]`` where
  ``deg(p)`` counts only the neighbours inside the image (Neumann border);
- Dirichlet pixel (``mask[p]`` True): ``u[p] = values[p]``.

Moving the Dirichlet neighbours to the right-hand side gives
``A u_free = b`` with ``A = deg - adjacency(free)``, symmetric positive
definite whenever every connected component of the free pixels touches a
Dirichlet pixel.

Pure Neumann islands.  A 4-connected component of free pixels that touches no
Dirichlet pixel is closed under taking neighbours, so it is the whole grid:
an island exists exactly when the mask is empty.  Its solution is defined
only up to a constant (and exists only if ``sum(f) == 0``).  The rule used
everywhere (:func:`pin_islands`): pin the top-left pixel to 0, i.e. make it
Dirichlet with value 0.  For a compatible ``f`` this is the exact solution
with ``u[0, 0] == 0``; otherwise every equation but the pinned pixel's holds.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError

#: Value given to the pixel pinned in a mask with no Dirichlet pixel.
ISLAND_PIN_VALUE = 0.0


def check_inputs(mask, values, f=None):
    """Validate and normalise ``mask`` (H×W bool), ``values`` and ``f`` (H×W×3).

    Returns
    -------
    mask : (H, W) bool ndarray
    values : (H, W, 3) float32 ndarray
    f : (H, W, 3) float32 ndarray or None
    """
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.size == 0:
        raise InputError(f"mask must be a non-empty H×W array, got shape {mask.shape}")
    mask = mask.astype(bool, copy=False)
    shape = mask.shape + (3,)
    out = [mask]
    for name, arr in (("values", values), ("f", f)):
        if arr is None:
            out.append(None)
            continue
        arr = np.asarray(arr, dtype=np.float32)
        if arr.shape != shape:
            raise InputError(f"{name} must have shape {shape} (H×W×3 like the mask), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{name} contains NaN or infinite values")
        out.append(arr)
    return tuple(out)


def pin_islands(mask, values):
    """Apply the pure-Neumann rule: pin pixel (0, 0) to 0 if the mask is empty.

    Parameters
    ----------
    mask : (H, W) bool ndarray
    values : (H, W, 3) float ndarray

    Returns
    -------
    mask, values : the inputs, or pinned copies
    pinned : bool, whether a pixel was pinned
    """
    if mask.any():
        return mask, values, False
    mask = mask.copy()
    values = np.array(values, dtype=np.float32, copy=True)
    mask[0, 0] = True
    values[0, 0] = ISLAND_PIN_VALUE
    return mask, values, True


def build_system(mask, values, f):
    """Assemble the sparse system of the free pixels.

    Parameters
    ----------
    mask : (H, W) bool
        Dirichlet pixels (after :func:`pin_islands` if it may be empty).
    values : (H, W, 3) float
        Dirichlet values (read on the mask only).
    f : (H, W, 3) float
        Right-hand side (the Laplacian; read off the mask only).

    Returns
    -------
    A : (n, n) scipy.sparse.csr_matrix, float64
        ``deg - adjacency`` of the n free pixels, SPD.
    b : (n, 3) float64 ndarray
        ``-f + sum of Dirichlet neighbour values``.
    free_index : (H, W) int64 ndarray
        Row of each free pixel in ``A``; -1 on Dirichlet pixels.
    """
    mask, values, f = check_inputs(mask, values, f)
    H, W = mask.shape
    free = ~mask
    free_index = np.full((H, W), -1, dtype=np.int64)
    n = int(free.sum())
    free_index[free] = np.arange(n)
    values64 = values.astype(np.float64)

    deg = np.zeros((H, W), dtype=np.float64)
    rows, cols = [], []
    b = -f.astype(np.float64)[free]
    # Each of the four directions: neighbour q = p + (dy, dx), both inside.
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        ys = slice(max(0, -dy), H - max(0, dy))
        xs = slice(max(0, -dx), W - max(0, dx))
        yq = slice(max(0, dy), H - max(0, -dy))
        xq = slice(max(0, dx), W - max(0, -dx))
        deg[ys, xs] += 1.0
        p_idx = free_index[ys, xs]
        q_idx = free_index[yq, xq]
        both = (p_idx >= 0) & (q_idx >= 0)
        rows.append(p_idx[both])
        cols.append(q_idx[both])
        # Dirichlet neighbour of a free pixel: its value moves to b.
        dn = (p_idx >= 0) & (q_idx < 0)
        np.add.at(b, p_idx[dn], values64[yq, xq][dn])
    rows = np.concatenate(rows + [np.arange(n)])
    cols = np.concatenate(cols + [np.arange(n)])
    data = np.concatenate([-np.ones(len(rows) - n), deg[free]])
    A = sp.csr_matrix((data, (rows, cols)), shape=(n, n))
    return A, b, free_index


def scatter_solution(mask, values, free_index, u_free):
    """H×W×3 float64 image: ``values`` on the mask, ``u_free`` elsewhere."""
    u = np.array(values, dtype=np.float64, copy=True)
    u[free_index >= 0] = u_free
    return u


def reference_solve(mask, values, f):
    """Exact solve of the discrete problem with SuperLU (CPU, float64).

    Parameters
    ----------
    mask : (H, W) bool
    values, f : (H, W, 3) float

    Returns
    -------
    (H, W, 3) float64 ndarray
    """
    mask, values, f = check_inputs(mask, values, f)
    mask, values, _ = pin_islands(mask, values)
    A, b, free_index = build_system(mask, values, f)
    if A.shape[0] == 0:
        return values.astype(np.float64)
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")
    return scatter_solution(mask, values, free_index, lu.solve(b))
