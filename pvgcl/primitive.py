"""What the primitives of a PVG share: a level, an owner told of edits,
read-only arrays and checked choices."""
from __future__ import annotations

import copy

import numpy as np

from ._validate import as_number
from .errors import InputError


def readonly(array: np.ndarray) -> np.ndarray:
    """A read-only copy of ``array``, or ``array`` itself when it already is
    read-only and owns its memory (nothing else can write to it without first
    making it writable on purpose): the vectorizer and the loader hand over
    their fresh megapixel arrays so, with :func:`freeze`."""
    if isinstance(array, np.ndarray) and array.base is None and not array.flags.writeable:
        return array
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


def freeze(*arrays) -> None:
    """Make fresh arrays read-only, so that a model object keeps them without a
    copy (see :func:`readonly`); views and non-arrays are left as they are."""
    for array in arrays:
        if isinstance(array, np.ndarray) and array.base is None:
            array.setflags(write=False)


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
