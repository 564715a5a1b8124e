"""Semantic recolouring of one part (hair colour and the like).

Only the boundary colours of the part's curve sides change, so the part's
own light survives twice over: the lightness variation along and across its
curves (strand highlights, shading) is kept by construction, and the middle
and top levels (regions, fine and residual fields, and the photo's detail
on the curve pixels) are kept as they are.  The other side of a border
curve is not touched, so nothing bleeds over the part's outline.
"""
from __future__ import annotations

import re

import numpy as np

from ..errors import InputError
from ..model import HierarchicalPVG
from .transfer import (FACE_PARTS, PartColours, move_sides, part_distribution, part_of,
                       part_sides, rgb_to_lab)

_HEX = re.compile(r"#?([0-9a-fA-F]{6}|[0-9a-fA-F]{3})")
_TRIPLE = re.compile(r"\s*([^,\s]+)\s*,\s*([^,\s]+)\s*,\s*([^,\s]+)\s*")
_COLOUR_FORMS = "'#rrggbb', '#rgb' or 'r,g,b' with numbers in [0, 1]"


def parse_color(color) -> np.ndarray:
    """An RGB colour in [0, 1] from ``'#6b3a2a'``, ``'#abc'``, ``'0.4,0.2,0.1'``
    or a 3-sequence of numbers in [0, 1].

    Raises
    ------
    InputError
        ``bad colour …`` naming the accepted forms.
    """
    if isinstance(color, str):
        text = color.strip()
        m = _HEX.fullmatch(text)
        if m:
            digits = m.group(1)
            if len(digits) == 3:
                digits = "".join(d * 2 for d in digits)
            return np.array([int(digits[i:i + 2], 16) for i in (0, 2, 4)], np.float64) / 255
        m = _TRIPLE.fullmatch(text)
        parts = m.groups() if m else None
    else:
        parts = color
    try:
        rgb = np.asarray(parts, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        rgb = None
    if rgb is None or rgb.shape != (3,) or not np.all(np.isfinite(rgb)) \
            or rgb.min() < 0 or rgb.max() > 1:
        raise InputError(f"bad colour {color!r}: use {_COLOUR_FORMS}")
    return rgb


def hue_shift(mean_lab, target_lab, lightness=True):
    """The Lab map that moves a part's mean colour onto a target colour.

    ``a, b`` shift by the target's minus the mean's, so the part takes the
    target's hue and chroma and keeps its own colour variation.  With
    ``lightness``, ``L`` goes through the monotone piecewise-linear map that
    sends 0, the mean and 100 to 0, the target and 100: lightness order and
    relative variation (strand highlights, shading) are kept, and lightened
    highlights cannot pass white.  Without it, ``L`` is kept.
    """
    mean = np.asarray(mean_lab, np.float64)
    target = np.asarray(target_lab, np.float64)
    m = float(np.clip(mean[0], 1.0, 99.0))
    t = float(np.clip(target[0], 0.0, 100.0))

    def transform(lab):
        out = np.array(lab, np.float64, copy=True)
        out[:, 1:] += target[1:] - mean[1:]
        if lightness:
            L = np.clip(out[:, 0], 0.0, 100.0)
            out[:, 0] = np.where(L <= m, t * L / m, t + (100.0 - t) * (L - m) / (100.0 - m))
        return out

    return transform


def recolor(pvg: HierarchicalPVG, part, color=None, transform=None, lightness=True,
            curves=None) -> HierarchicalPVG:
    """Recolour one semantic part, keeping its luminance variation.

    Parameters
    ----------
    pvg : HierarchicalPVG
        Left untouched.
    part : str
        A curve side label (``"hair"``, ``"lip"``, ``"skin"``, …; groups as
        in :func:`~pvgcl.edit.transfer.transfer_colors`).
    color : str or (3,) array_like, optional
        The part's new mean colour (see :func:`parse_color`): a shift of hue
        and chroma, and of lightness when ``lightness`` (:func:`hue_shift`).
    transform : callable, optional
        Instead of ``color``: ``transform(lab) -> lab`` on (N, 3) CIE Lab
        colours of the part's curve sides, for any other edit.
    lightness : bool
        With ``color``, move the part's mean lightness to the colour's too.
    curves : iterable of int, optional
        Restrict the edit to these curve indices (e.g. chosen strands for a
        highlighting edit); default every curve of the part.

    Each colour moves by its membership of the part's colour model
    (:class:`~pvgcl.edit.transfer.PartColours`), so a side mislabelled with
    the part (the wall beside a hair outline) keeps its colour.

    Returns
    -------
    HierarchicalPVG
        A copy whose part sides have new boundary colours.

    Raises
    ------
    InputError
        For a bad colour, neither or both of ``color`` and ``transform``, a
        transform that does not return (N, 3) finite values, or a part the
        PVG does not have.
    """
    if (color is None) == (transform is None):
        raise InputError("recolor needs exactly one of color= and transform=")
    if transform is not None and not callable(transform):
        raise InputError("transform must be a callable transform(lab) -> lab")
    target = None if color is None else parse_color(color)
    name = part_of(str(part))
    sides = part_sides(pvg).get(name)
    if not sides:
        raise InputError(f"the PVG has no curves bordering {part!r}")
    if curves is not None:
        chosen = {int(i) for i in curves}
        sides = [(i, s) for i, s in sides if i in chosen]
        if not sides:
            raise InputError(f"none of the chosen curves borders {part!r}")
    lab, w = part_distribution(pvg, sides)
    model = PartColours(lab, w)
    if target is not None:
        share = w * model.membership(lab)
        mean = (lab * share[:, None]).sum(0) / max(share.sum(), 1e-12)
        transform = hue_shift(mean, rgb_to_lab(target), lightness)
    out = pvg.copy()
    move_sides(out.curves, sides, _checked(transform), model,
               one_part_edges=name not in FACE_PARTS)
    return out


def _checked(transform):
    def apply(lab):
        new = np.asarray(transform(lab), np.float64)
        if new.shape != lab.shape or not np.all(np.isfinite(new)):
            raise InputError(f"transform must return finite (N, 3) Lab colours, got "
                             f"shape {new.shape}")
        return new
    return apply
