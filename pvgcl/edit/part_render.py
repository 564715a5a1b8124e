"""A colour edit of a part carried to the pixels between its curves.

Moving only a part's curve colours moves its render by a smooth field that
interpolates the colour change between the curves: the part's detail (hair
strands, shading) keeps its old contrast, so dark hair made blonde turns
flat, like a wig.  :func:`recolour_pixels` makes the edited PVG render each
pixel of the part as the edit maps that pixel's own colour, by the share the
colour belongs to the part (:meth:`~pvgcl.edit.transfer.PartColours.membership`),
fading out just past the part's curves (:func:`part_change`), so strands keep
their relative contrast.  The difference is written into the residual field
(its Laplacian, potential and curve-pixel offsets), so the PVG stays a PVG:
levels, retouching and 2× renders work, and it renders the recoloured image
exactly, up to the solver's tolerance.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..light import laplacian5
from .part_pixels import part_map
from .transfer import lab_to_rgb, part_of, rgb_to_lab

#: The top-level field the pixel change is written into.
CARRIER = "residual"
#: Past the part's curves the edit fades out over this share of the image's
#: long side: a real outline is a soft band (wisps, blur) about its curve.
BLEND_SHARE = 0.008


def recolour_pixels(before, after, part, transform, model, device=None) -> bool:
    """Make ``after`` (``before`` with the part's curve colours moved) render
    the part's pixels of ``before`` mapped by ``transform``.

    Parameters
    ----------
    before, after : HierarchicalPVG
        ``after`` is changed in place (its residual field).
    part : str
        The part (:func:`~pvgcl.edit.transfer.part_of` of curve labels).
    transform : callable
        ``transform(lab) -> lab`` on (N, 3) CIE Lab colours.
    model : PartColours
        The part's colour model.
    device : optional
        For the render of ``before``.

    Returns
    -------
    bool
        False (nothing done) when ``before`` has no enabled residual field
        with a non-zero coefficient to carry the change.
    """
    from ..rasterize import rasterize
    from ..renderer import render

    field = before.fields.get(CARRIER)
    if field is None or not field.enabled or field.coefficient == 0:
        return False
    photo = render(before, device=device)
    codes, names = part_map(before, 1.0)
    inside = np.isin(codes, [k for k, name in enumerate(names) if part_of(name) == part])
    if not inside.any():
        return False
    reach = max(1.0, BLEND_SHARE * max(before.width, before.height))
    change = part_change(np.clip(photo, 0.0, 1.0), inside, transform, model, reach)
    system = rasterize(after)
    # the curve pixels render their values: the target less what they hold now
    on_curves = np.where(system.mask[..., None], photo + change - system.values, 0.0)
    carrier = after.fields[CARRIER]
    scale = 1.0 / carrier.coefficient
    boundary = (0.0 if carrier.boundary is None else carrier.boundary) + scale * on_curves
    potential = None if carrier.potential is None else carrier.potential + scale * change
    after.set_field(CARRIER, carrier.laplacian + scale * laplacian5(change),
                    boundary=boundary, enabled=carrier.enabled,
                    coefficient=carrier.coefficient, potential=potential)
    return True


def part_change(shown, inside, transform, model, reach) -> np.ndarray:
    """The change (H, W, 3), float32, that recolours a part's pixels of ``shown``.

    Each pixel moves to ``transform`` (in CIE Lab) of its own colour by the
    share ``w · membership``: the membership of its colour in the part's
    model (a skin-coloured gap between strands keeps its colour), and ``w``
    1 inside the part's curves, fading to 0 over ``reach`` pixels past them
    (a wisp over the skin moves with the hair; the skin beside it, not of
    the hair's colours, does not).
    """
    away = cv2.distanceTransform((~inside).astype(np.uint8), cv2.DIST_L2, 3)
    near = np.clip(1.0 - away / reach, 0.0, 1.0)
    where = near > 0
    lab = rgb_to_lab(shown[where])
    share = (near[where] * model.membership(lab))[:, None]
    change = np.zeros(shown.shape, np.float32)
    change[where] = lab_to_rgb(lab + share * (np.asarray(transform(lab)) - lab)) - shown[where]
    return change
