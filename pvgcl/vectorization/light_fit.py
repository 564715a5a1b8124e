"""The amplitude of one candidate soft light on a blob's fit area (step 4 of
:mod:`.regions`): a weighted least-squares fit of ``amplitude·m̂`` plus a
background, per channel, with the area's weights and data prepared once per
blob for all its candidates; and the non-negative least squares of the
joint refit (:func:`nonnegative_least_squares`)."""
from __future__ import annotations

import numpy as np

#: A highlight's channels stay within this share of their mean (near-white light).
MAX_CHROMA = 0.25
#: A shadow darkens the skin by at most this share.
MAX_SHADE = 0.9
#: Non-negative least squares: a gradient component within this multiple of
#: ``eps · n`` times the largest normal-equation entry counts as zero
#: (round-off), and at most NNLS_ITERATIONS_PER_COLUMN · n columns enter.
NNLS_TOLERANCE = 10.0
NNLS_ITERATIONS_PER_COLUMN = 3


class FitArea:
    """What every candidate of one blob is fitted on: the box ``((r0, r1),
    (c0, c1))`` of the weights, the weights ``w`` (h, w) and data ``d``
    (h, w, 3) there as float64, ``energy = Σ w·|d|²`` and the background's
    sums ``Σ w`` and ``Σ w·d`` (its design column is a constant)."""

    def __init__(self, box, weight, data):
        (r0, r1), (c0, c1) = self.box = box
        self.w = weight[r0:r1, c0:c1].astype(np.float64)
        self.d = data[r0:r1, c0:c1].astype(np.float64)
        flat_w, flat_d = self.w.ravel(), self.d.reshape(-1, 3)
        self.energy = float(flat_w @ (flat_d * flat_d).sum(axis=1))
        self.sum_w = float(flat_w.sum())
        self.sum_wd = flat_w @ flat_d


def fit_area(data, weight):
    """The :class:`FitArea` of ``weight`` (h, w) and ``data`` (h, w, 3), or None
    where every weight is zero."""
    box = bounds(weight)
    return None if box is None else FitArea(box, weight, data)


def amplitude_fit(kind, prof, area, base):
    """Least-squares amplitude of one candidate profile on ``area`` (a
    :class:`FitArea`): ``(amplitude (3,), residual energy, residual energy
    of the background alone)``; None when the light has the wrong sign.

    The data are fitted as ``amplitude·m̂ + c₀`` per channel on the fit
    area: the constant takes the light the light-free skin left around the
    blob (a bright forehead beneath a highlight), so the amplitude is the
    blob's own."""
    y0, x0, m = prof
    (r0, r1), (c0, c1) = area.box
    # the profile is zero outside its window: the sums run over the part of
    # the window on the fit area (both are windows of the working grid)
    ya, yb = max(y0, r0), min(y0 + m.shape[0], r1)
    xa, xb = max(x0, c0), min(x0 + m.shape[1], c1)
    if yb <= ya or xb <= xa:
        return None
    mm = m[ya - y0:yb - y0, xa - x0:xb - x0].astype(np.float64).ravel()
    w = area.w[ya - r0:yb - r0, xa - c0:xb - c0].ravel()
    d = area.d[ya - r0:yb - r0, xa - c0:xb - c0].reshape(-1, 3)
    wm = w * mm
    # the normal equations of the design [m̂, 1] and their right-hand side
    n00, n01, n11 = float(wm @ mm), float(wm.sum()), area.sum_w
    det = n00 * n11 - n01 * n01
    if abs(det) < 1e-12 or n00 < 1e-9:
        return None
    rhs0, rhs1 = wm @ d, area.sum_wd
    coef = np.array([n11 * rhs0 - n01 * rhs1, n00 * rhs1 - n01 * rhs0]) / det
    energy = area.energy
    before = energy - float(rhs1 @ rhs1) / n11
    left = energy - float(coef[0] @ rhs0 + coef[1] @ rhs1)
    amp = coef[0].copy()
    if kind == "highlight":
        mean = float(amp.mean())
        if mean <= 0:
            return None
        amp = mean + np.clip(amp - mean, -MAX_CHROMA * mean, MAX_CHROMA * mean)
    else:
        colour = (wm @ base[ya:yb, xa:xb].reshape(-1, 3)) / max(n01, 1e-12)
        shade = -float(amp @ colour) / max(float(colour @ colour), 1e-12)
        if shade <= 0:
            return None
        amp = -min(shade, MAX_SHADE) * colour
    return amp, left, before


def bounds(weight):
    """Rows and columns ``((r0, r1), (c0, c1))`` of the non-zero part of ``weight``."""
    rows = np.flatnonzero(weight.any(axis=1))
    cols = np.flatnonzero(weight.any(axis=0))
    if rows.size == 0:
        return None
    return (rows[0], rows[-1] + 1), (cols[0], cols[-1] + 1)


def nonnegative_least_squares(design, target) -> np.ndarray:
    """``argmin ‖design · x − target‖₂`` over ``x ≥ 0``: Lawson and Hanson's
    active-set method ("Solving Least Squares Problems", 1974, ch. 23) on
    the normal equations.

    The problems here are small (a few thousand rows, a dozen columns of
    full rank), and ``scipy.optimize`` costs ~0.35 s of CPU to import, once
    per worker process of a dataset run: that is why it is not used.  The
    Gram matrix is formed once; every step after that is on ``n × n``
    arrays.

    Parameters
    ----------
    design : (m, n) array
        Of full column rank.
    target : (m,) array

    Returns
    -------
    (n,) float64
        The solution (where round-off cycles, the last feasible iterate).
    """
    a = np.asarray(design, np.float64)
    b = np.asarray(target, np.float64)
    gram, rhs = a.T @ a, a.T @ b
    n = gram.shape[0]
    # a gradient component this close to zero is round-off
    tol = NNLS_TOLERANCE * np.finfo(np.float64).eps * n * max(
        float(np.abs(gram).max(initial=0.0)), float(np.abs(rhs).max(initial=0.0)))
    x = np.zeros(n)
    passive = np.zeros(n, bool)
    for _ in range(NNLS_ITERATIONS_PER_COLUMN * n):
        gradient = rhs - gram @ x
        entering = np.flatnonzero(~passive & (gradient > tol))
        if entering.size == 0:
            break
        passive[entering[np.argmax(gradient[entering])]] = True
        before = x
        x = _passive_step(gram, rhs, x, passive)
        if np.array_equal(x, before):   # the column left at once: no progress left
            break
    return x


def _passive_step(gram, rhs, x, passive) -> np.ndarray:
    """Lawson–Hanson's inner loop: the least squares on the ``passive``
    columns, stepping back to the feasible set (and dropping the columns that
    reach zero, from ``passive`` in place) until every passive value is
    positive."""
    while passive.any():
        index = np.flatnonzero(passive)
        s = np.zeros_like(x)
        s[index] = np.linalg.solve(gram[np.ix_(index, index)], rhs[index])
        blocking = np.flatnonzero(passive & (s <= 0))
        if blocking.size == 0:
            return s
        # the longest step from x towards s that keeps every value ≥ 0
        gap = x[blocking] - s[blocking]
        steps = np.divide(x[blocking], gap, out=np.zeros_like(gap), where=gap > 0)
        first = blocking[np.argmin(steps)]
        x = x + float(steps.min()) * (s - x)
        x[first] = 0.0
        passive &= x > 0
        x[~passive] = 0.0
    return x
