"""What the primitives of a PVG share: a level, an owner told of edits,
read-only arrays and checked choices."""
from __future__ import annotations

import copy

import numpy as np

from ._validate import as_number
from .errors import InputError


def readonly(array: np.ndarray) -> np.ndarray:
    """A read-only copy of ``array``."""
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


def shift(dx, dy) -> np.ndarray:
    """A checked translation ``(dx, dy)``, float64."""
    return np.array([as_number(dx, "dx"), as_number(dy, "dy")], dtype=np.float64)


def choice(value, allowed, name):
    """``value`` if it is one of ``allowed``, else an InputError naming ``name``."""
    if value not in allowed:
        raise InputError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


class Primitive:
    """Something that belongs to one level of one PVG and reports its edits."""

    level = ""

    def __init__(self):
        self._owner = None

    @property
    def owner(self):
        """The PVG the primitive belongs to, or None."""
        return self._owner

    @owner.setter
    def owner(self, pvg):
        self._owner = pvg

    def detached_copy(self):
        """A shallow copy owned by nobody (the arrays are read-only, so shared)."""
        clone = copy.copy(self)
        clone._owner = None
        return clone

    def _changed(self):
        if self._owner is not None:
            self._owner.note_change(self.level)
