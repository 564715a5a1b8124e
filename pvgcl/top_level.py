"""The top level's part of the system: the fields' Laplacian and curve-pixel offsets."""
from __future__ import annotations

import numpy as np

from .base_level import rasterize_base
from .levels import FIELD_KIND_OF, parse_levels
from .render_grid import scaled_shape

def top_laplacian(pvg, kinds, scale: float = 1.0) -> np.ndarray:
    """The top-level part of ``f``: ``Σ coefficient·field`` of the rendered fields.

    At ``scale ≠ 1`` each field is regenerated on the render grid from its
    potential (:mod:`pvgcl.regrid`): the potential is resized (Lanczos with
    back-projection when enlarging, area averaging when reducing) and its
    5-point Laplacian taken on the render grid.

    Returns
    -------
    (H, W, 3) float32
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    fields = list(_rendered_fields(pvg, kinds))
    if (h, w) != pvg.shape and fields:
        from .regrid import Resize, field_sources, regrid_field
        sources = field_sources(pvg, [f.name for f in fields])
        grid = Resize((h, w))
        terms = [(np.float32(f.coefficient), regrid_field(sources[f.name], grid)[0])
                 for f in fields]
    else:
        terms = [(np.float32(f.coefficient), f.laplacian) for f in fields]
    return _sum_of_products(terms, (h, w, 3), from_zero=True)


#: float32 elements per step of :func:`_sum_of_products` (256 KiB, well inside L2).
_CHUNK = 1 << 16


def _sum_of_products(terms, shape, from_zero: bool):
    """``Σ c·a`` over ``terms`` (pairs of a float32 scalar and a float32 array
    of ``shape``), added left to right: ``0 + c₁a₁ + c₂a₂ + …`` with
    ``from_zero``, else ``c₁a₁ + c₂a₂ + …``.

    The same float32 operations in the same order as whole-array numpy
    (``f = zeros; f += c·a`` per term), but evaluated a cache-sized chunk at a
    time, so that each product and partial sum stays in cache instead of
    taking one pass over memory each (2× faster for one 1024² field).
    Without terms, zeros.
    """
    if not terms:
        return np.zeros(shape, dtype=np.float32)
    out = np.empty(shape, dtype=np.float32)
    flat = out.reshape(-1)
    parts = [(c, np.ascontiguousarray(a).reshape(-1)) for c, a in terms]
    scratch = np.empty(min(_CHUNK, flat.size), dtype=np.float32)
    for i in range(0, flat.size, _CHUNK):
        chunk = flat[i:i + _CHUNK]
        tmp = scratch[:len(chunk)]
        if from_zero:
            chunk.fill(0.0)
        for k, (c, a) in enumerate(parts):
            if k == 0 and not from_zero:
                np.multiply(c, a[i:i + _CHUNK], out=chunk)
            else:
                np.multiply(c, a[i:i + _CHUNK], out=tmp)
                chunk += tmp
    return out


def _rendered_fields(pvg, kinds):
    for name, field in pvg.fields.items():
        if FIELD_KIND_OF[name] in kinds and field.enabled and field.coefficient != 0:
            yield field


def top_boundary(pvg, kinds, scale: float = 1.0, base=None):
    """The top level's colour offsets on curve pixels, ``Σ coefficient·boundary``.

    At ``scale ≠ 1`` they are regenerated for the curve pixels of the render
    grid (:func:`pvgcl.regrid.regrid_field`), which needs that grid's
    base level: ``base`` is :func:`rasterize_base`'s ``(mask, values,
    sides)`` at ``scale`` (computed when not given).  Returns ``None`` when
    no rendered field has a boundary.

    Returns
    -------
    (H, W, 3) float32 or None
    """
    kinds = parse_levels(kinds) if not isinstance(kinds, frozenset) else kinds
    h, w = scaled_shape(pvg, scale)
    fields = [f for f in _rendered_fields(pvg, kinds) if f.boundary is not None]
    if not fields:
        return None
    if (h, w) == pvg.shape:
        terms = [(np.float32(f.coefficient), f.boundary) for f in fields]
    else:
        from .regrid import Resize, field_sources, regrid_field
        if base is None:
            base = rasterize_base(pvg, scale, sides=True)
        sources = field_sources(pvg, [f.name for f in fields])
        grid = Resize((h, w))
        terms = [(np.float32(f.coefficient),
                  regrid_field(sources[f.name], grid, base, laplacian=False)[1]) for f in fields]
    return _sum_of_products(terms, (h, w, 3), from_zero=False)
