"""Which levels and primitive kinds a render includes."""
from __future__ import annotations

from .errors import InputError

#: Primitive kinds, and which level each belongs to.
PRIMITIVE_KINDS = ("dc", "hpr", "spr", "fpr", "rpr")
LEVEL_KINDS = {"base": ("dc",), "middle": ("hpr", "spr"), "top": ("fpr", "rpr")}
REGION_KIND_OF = {"highlight": "hpr", "shadow": "spr"}
FIELD_KIND_OF = {"fine": "fpr", "residual": "rpr"}


def parse_levels(levels=None) -> frozenset:
    """The primitive kinds a ``levels`` specification selects.

    Parameters
    ----------
    levels : None, str or iterable of str
        ``None`` or ``"all"`` selects everything.  Otherwise names among the
        levels ``"base"``, ``"middle"``, ``"top"`` and the primitive kinds
        ``"dc"``, ``"hpr"``, ``"spr"``, ``"fpr"``, ``"rpr"``, given as an
        iterable or one string separated by ``+``, ``,`` or spaces
        (``"base+top"``, ``"dc,hpr"``).

    Returns
    -------
    frozenset of str
        Primitive kinds; ``"dc"`` is always included.
    """
    if levels is None:
        return frozenset(PRIMITIVE_KINDS)
    if isinstance(levels, str):
        names = levels.replace("+", " ").replace(",", " ").split()
    else:
        try:
            names = [str(n) for n in levels]
        except TypeError:
            raise InputError(f"levels must be a string or a list of names, got {levels!r}") from None
    kinds = {"dc"}
    for name in names:
        key = name.strip().lower()
        if key == "all":
            kinds.update(PRIMITIVE_KINDS)
        elif key in LEVEL_KINDS:
            kinds.update(LEVEL_KINDS[key])
        elif key in PRIMITIVE_KINDS:
            kinds.add(key)
        else:
            raise InputError(f"unknown level {name!r}: use base, middle, top, all "
                             "or the kinds dc, hpr, spr, fpr, rpr")
    return frozenset(kinds)
