"""Common expression edits, built on :func:`~pvgcl.edit.deform` and :func:`~pvgcl.edit.landmarks`.

Each helper moves a few named facial points and pins their neighbours (so
the edit stays on the part), in units of the part's own size, and returns a
new PVG.  ``amount`` is about 0–1 for a visible but natural change; negative
values do the opposite (a frown, narrowed eyes, lowered brows).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .deform import deform
from .landmarks import landmarks

#: Smile: the mouth corners rise by this fraction of the mouth's width per
#: unit amount, and move outwards by the second.
SMILE_LIFT, SMILE_WIDEN = 0.12, 0.04
#: Open eyes: the upper lid rises, the lower lid drops, by these fractions of
#: the eye's width per unit amount.
LID_RAISE, LID_DROP = 0.12, 0.03
#: Raise brows: by this fraction of the distance between the eye centres.
BROW_RAISE = 0.08


def _amount(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"amount must be a number, got {value!r}") from None
    if not math.isfinite(value) or abs(value) > 3:
        raise InputError(f"amount must be a number in [-3, 3], got {value}")
    return value


def _need(points, names, edit):
    missing = [n for n in names if n not in points]
    if missing:
        raise InputError(f"{edit} needs the landmarks {', '.join(missing)}, which were not found "
                         "(vectorize with a face parsing, or pass detector=YuNet model)")
    return [np.asarray(points[n], np.float64) for n in names]


def _edit(pvg, moves, anchors, points, **kwargs):
    """Deform with ``moves`` (name → displacement) and the ``anchors`` found held fixed."""
    names = list(moves) + [n for n in anchors if n in points and n not in moves]
    src = np.array([points[n] for n in names], np.float64)
    dst = src + np.array([moves.get(n, (0.0, 0.0)) for n in names], np.float64)
    h, w = pvg.shape
    dst[:, 0] = np.clip(dst[:, 0], -0.5, w - 0.5)
    dst[:, 1] = np.clip(dst[:, 1], -0.5, h - 0.5)
    return deform(pvg, src, dst, **kwargs)


def smile(pvg, amount=0.5, *, points=None, detector=None, **kwargs):
    """Lift (``amount > 0``) or drop the mouth corners.

    Parameters
    ----------
    pvg : HierarchicalPVG
    amount : float
        0.5 lifts each corner by 6 % of the mouth's width.
    points : dict, optional
        Landmarks (default :func:`landmarks` of ``pvg``).
    detector : path, optional
        YuNet model for :func:`landmarks`.
    **kwargs
        Passed to :func:`deform` (``stiffness``, ``radius``, ``fine``,
        ``residual_model``).
    """
    a = _amount(amount)
    points = landmarks(pvg, detector) if points is None else points
    left, right = _need(points, ("mouth_left", "mouth_right"), "smile")
    width = float(np.hypot(*(right - left)))
    along = (right - left) / max(width, 1e-9)
    up = np.array([along[1], -along[0]])
    lift, widen = SMILE_LIFT * a * width * up, SMILE_WIDEN * a * width * along
    moves = {"mouth_left": lift - widen, "mouth_right": lift + widen}
    anchors = ("upper_lip", "lower_lip", "nose_tip", "chin", "eye_left_centre",
               "eye_right_centre")
    return _edit(pvg, moves, anchors, points, **kwargs)


def open_eyes(pvg, amount=0.5, *, points=None, detector=None, **kwargs):
    """Open (``amount > 0``) or narrow the eyes: upper lids up, lower lids down.

    ``amount = 0.5`` raises each upper lid by 6 % of the eye's width.  Other
    parameters as for :func:`smile`.
    """
    a = _amount(amount)
    points = landmarks(pvg, detector) if points is None else points
    moves, anchors = {}, []
    for side in ("left", "right"):
        outer, inner, top, bottom = _need(points, [f"eye_{side}_{k}" for k in
                                                   ("outer", "inner", "top", "bottom")],
                                          "open_eyes")
        width = float(np.hypot(*(outer - inner)))
        moves[f"eye_{side}_top"] = (0.0, -LID_RAISE * a * width)
        moves[f"eye_{side}_bottom"] = (0.0, LID_DROP * a * width)
        anchors += [f"eye_{side}_outer", f"eye_{side}_inner", f"brow_{side}_centre",
                    f"brow_{side}_outer", f"brow_{side}_inner"]
    return _edit(pvg, moves, anchors + ["nose_tip"], points, **kwargs)


def raise_brows(pvg, amount=0.5, *, points=None, detector=None, **kwargs):
    """Raise (``amount > 0``) or lower the eyebrows.

    ``amount = 0.5`` raises them by 4 % of the distance between the eye
    centres.  Other parameters as for :func:`smile`.
    """
    a = _amount(amount)
    points = landmarks(pvg, detector) if points is None else points
    left, right = _need(points, ("eye_left_centre", "eye_right_centre"), "raise_brows")
    rise = BROW_RAISE * a * float(np.hypot(*(right - left)))
    moves = {}
    for side in ("left", "right"):
        names = [f"brow_{side}_{k}" for k in ("outer", "inner", "centre")]
        _need(points, names, "raise_brows")
        moves.update({n: (0.0, -rise) for n in names})
    anchors = [f"eye_{s}_{k}" for s in ("left", "right") for k in ("outer", "inner", "top")]
    return _edit(pvg, moves, anchors + ["nose_tip"], points, **kwargs)
