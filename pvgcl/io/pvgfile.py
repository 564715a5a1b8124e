"""The ``.pvg`` file format: a zip container with a JSON manifest and arrays.

Layout (format ``"pvgcl.pvg"``, version 1)::

    manifest.json          format, version, width, height, curves, regions,
                           field settings, metadata
    fields/fine.npy        quantized potential of the fPR field's Laplacian (int16/int32)
    fields/fine_boundary.npy   quantized colour offsets on curve pixels (int16), if any
    fields/residual.npy, fields/residual_boundary.npy   the same for rPR

Curves and regions are stored exactly (JSON numbers round-trip float64).
A top-level field ``f`` (H×W×3 Laplacian) is stored through a *potential*
``φ`` with ``Δφ = f − mean(f)`` (the Neumann 5-point Laplacian, solved exactly
with a DCT), quantized to ``q = round(φ / step)`` with ``step =``
:data:`FIELD_STEP`, stored as its differences along rows (``q[:, 0]`` and
``q[:, x] − q[:, x−1]``: potentials are smooth, so these are small and deflate
well) and deflated.  Loading rebuilds ``f = Δ(step·q) + mean``.

A field's boundary (colour offsets on the curve pixels) is quantized directly
with step :data:`BOUNDARY_STEP`.

Error bound: the potential's quantization error ``d = φ' − φ`` has
``|d| ≤ step/2``.  The render error ``e`` solves ``Le = Ld`` off the DC mask
with ``e = b`` on it (``|b| ≤ BOUNDARY_STEP/2``, the boundary's error), so
``e − d`` is discrete-harmonic there and, by the maximum principle,
``|e| ≤ 2·max|d| + max|b| ≤ FIELD_STEP + BOUNDARY_STEP/2`` per unit of the
field's coefficient.  With ``FIELD_STEP = 1/4080`` and
``BOUNDARY_STEP = 1/8160`` a PVG with both fields at coefficient 1 renders
within ``2·(1/4080 + 1/16320) = 0.156/255`` of the original (plus float32
rounding and the solver's tolerance).

:func:`load` accepts only what :func:`save` writes: anything else raises
:class:`~pvgcl.errors.PVGFormatError` naming the problem, before any large
allocation.  Arrays are read with ``allow_pickle=False`` semantics (object
dtypes are refused from the header).
"""
from __future__ import annotations

import io
import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputError, PVGFormatError
from ..laplacian import laplacian_numpy
from .._validate import as_path, check_size
from ..model import FIELD_NAMES, HierarchicalPVG
from ..primitive import freeze
from . import fieldcodec
from .atomic import atomic_write
from .manifest import (MANIFEST, check_counts, check_members, check_size_types, check_version,
                       read_manifest, read_member)

FORMAT_NAME = "pvgcl.pvg"
FORMAT_VERSION = 2
#: Versions :func:`load` reads.
READABLE_VERSIONS = (1, 2)
#: Deflate level of the manifest (curves and regions as JSON).  Level 4, not
#: zlib's default 6: over the 13 shared portraits 3.0 instead of 8.8 ms of a
#: save for 3 KB (0.5 %) more per file.
MANIFEST_COMPRESSION = 4
#: Version 2 members of the top level (see :mod:`.fieldcodec`).
SUM_MEMBER = "fields/sum.img"
FINE_MEMBER = "fields/split.img"
#: Quantization step of the field potentials, in colour units (see module doc).
FIELD_STEP = 1.0 / 4080.0
#: Quantization step of the fields' colour offsets on curve pixels.
BOUNDARY_STEP = 1.0 / 8160.0
_FIELD_DTYPES = (np.dtype("<i2"), np.dtype("<i4"))


# ------------------------------------------------------------------ fields
def field_potential(f: np.ndarray, dtype=np.float64):
    """Potential ``φ`` and mean ``m`` with ``Δφ = f − m`` (Neumann 5-point Δ).

    The Neumann 5-point Laplacian is diagonalised by the type-II DCT, with
    eigenvalues ``2cos(πk/H) + 2cos(πl/W) − 4``; the constant mode (zero
    eigenvalue) is the mean, kept separately.

    Parameters
    ----------
    f : (H, W, 3) array
    dtype : float64 (the file format's exact potential) or float32 (twice as
        fast, for resampling the field on another grid)

    Returns
    -------
    phi : (H, W, 3) ``dtype``
    mean : (3,) float64
    """
    # scipy.fft costs ~0.3 s to import, and a save only solves when a field
    # carries no potential: a batch worker should not pay for it at start-up
    from scipy import fft
    f = np.asarray(f, dtype=dtype)
    h, w = f.shape[:2]
    mean = f.mean(axis=(0, 1))
    lam = (2 * np.cos(np.pi * np.arange(h) / h) - 2)[:, None] + \
          (2 * np.cos(np.pi * np.arange(w) / w) - 2)[None, :]
    lam[0, 0] = 1.0  # the constant mode carries no potential
    spectrum = fft.dctn(f - mean.astype(dtype), type=2, axes=(0, 1), norm="ortho")
    spectrum /= lam[..., None].astype(dtype)
    spectrum[0, 0] = 0.0
    return fft.idctn(spectrum, type=2, axes=(0, 1), norm="ortho"), mean.astype(np.float64)


def quantize(values: np.ndarray, step: float) -> np.ndarray:
    """``round(values / step)`` as row differences, int16 where they fit, else int32."""
    q = np.rint(np.asarray(values, dtype=np.float64) / step)
    if q.size and max(-q.min(), q.max()) > 2 ** 30:
        raise InputError("a field is too large to store; it is not made of colours or "
                         "their Laplacians")
    d = np.diff(q.astype(np.int64), axis=1, prepend=0)
    if d.min(initial=0) >= np.iinfo(np.int16).min and d.max(initial=0) <= np.iinfo(np.int16).max:
        return d.astype("<i2")
    return d.astype("<i4")


def dequantize(d: np.ndarray, step: float) -> np.ndarray:
    """Inverse of :func:`quantize`, float64."""
    return np.cumsum(d, axis=1, dtype=np.int64) * step


def encode_field(f: np.ndarray, step: float = FIELD_STEP):
    """The stored form of a field's Laplacian: quantized potential and mean."""
    phi, mean = field_potential(f)
    return quantize(phi, step), mean


def decode_field(d: np.ndarray, mean, step: float = FIELD_STEP) -> np.ndarray:
    """Inverse of :func:`encode_field`: ``Δ(step·q) + mean`` as float32."""
    f = laplacian_numpy(dequantize(d, step)) + np.asarray(mean, dtype=np.float64)
    return f.astype(np.float32)


# -------------------------------------------------------------- manifest
def _light_json(state: dict) -> dict:
    """A region's (or origin's) strength and falloff keys: ``profile`` plus
    ``amplitude``/``feather`` (soft) or ``laplacian``/``delta`` (mesa)."""
    if state["profile"] == "mesa":
        return {"profile": "mesa", "laplacian": state["laplacian"].tolist(), "delta": state["delta"]}
    return {"profile": "soft", "amplitude": state["amplitude"].tolist(), "feather": state["feather"]}


def _region_json(r) -> dict:
    """A region's manifest entry; files of version 1 have no ``profile`` (mesa)."""
    origin = None
    if r.origin is not None:
        o = r.origin
        origin = {"polygon": o["polygon"].tolist(), "holes": [h.tolist() for h in o["holes"]],
                  "opacity": o["opacity"], **_light_json(o)}
    own = {"profile": r.profile, "laplacian": r.laplacian if r.profile == "mesa" else None, "delta": r.delta_as_given,
           "amplitude": r.amplitude, "feather": r.feather_as_given}
    return {"polygon": r.polygon.tolist(), "holes": [h.tolist() for h in r.holes],
            **_light_json(own), "delta": r.delta_as_given, "kind": r.kind, "blend": r.blend, "opacity": r.opacity,
            "label": r.label, "origin": origin}


def _curve_arrays_json(curves):
    """``(points, left, right)`` of every curve as JSON lists, computed for all
    curves at once (a portrait has hundreds): points whose coordinates are
    all whole numbers as integers (no ``.0``; they read back the same), and
    a side whose colours are all the same as that one colour."""
    if not curves:
        return [], [], []
    sizes = np.fromiter((len(c.points) for c in curves), np.int64, len(curves))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    points = np.concatenate([c.points for c in curves])
    whole = (np.logical_and.reduceat(np.all(np.mod(points, 1) == 0, axis=1), starts)
             & (np.maximum.reduceat(np.abs(points).max(axis=1), starts) < 2 ** 53))
    as_int = np.where(whole[np.repeat(np.arange(len(curves)), sizes)][:, None], points, 0)
    # each list only where some curve takes it (a portrait's points are all whole)
    rows_int = as_int.astype(np.int64).tolist() if whole.any() else []
    rows_float = points.tolist() if not whole.all() else []
    out_points = [(rows_int if w else rows_float)[a:a + n] for a, n, w in zip(starts, sizes, whole)]
    firsts = np.repeat(starts, sizes)            # each vertex's curve's first vertex
    colours = []
    for side in ("left", "right"):
        values = np.concatenate([getattr(c, side) for c in curves])
        flat = np.logical_and.reduceat(np.all(values == values[firsts], axis=1), starts)
        rows = values.tolist()
        colours.append([rows[a] if f else rows[a:a + n] for a, n, f in zip(starts, sizes, flat)])
    return out_points, colours[0], colours[1]


def manifest_of(pvg: HierarchicalPVG, arrays: dict, quality: int = fieldcodec.DEFAULT_QUALITY) -> dict:
    """The JSON manifest of ``pvg``; the array members it names go into ``arrays``."""
    curves = [{
        "points": points, "left": left, "right": right,
        "label": c.label,
        "side_labels": list(c.side_labels_as_given),
        "in_mask": c.in_mask,
    } for c, points, left, right in zip(pvg.curves, *_curve_arrays_json(pvg.curves))]
    regions = [_region_json(r) for r in pvg.regions]
    fields, top = _top_level(pvg, arrays, quality)
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "width": pvg.width,
        "height": pvg.height,
        "curves": curves,
        "regions": regions,
        "fields": fields,
        "top": top,
        "metadata": pvg.metadata,
    }


def _top_level(pvg: HierarchicalPVG, members: dict, quality: int):
    """The manifest's ``fields`` and ``top`` entries; coded images go into ``members``."""
    names = [n for n in FIELD_NAMES if n in pvg.fields]
    fields, potentials = {}, {}
    for name in names:
        field = pvg.fields[name]
        potentials[name], mean = fieldcodec.potential_of(field, field_potential)
        fields[name] = {"mean": mean.tolist(), "enabled": field.enabled,
                        "coefficient": field.coefficient, "boundary": None}
    if not names:
        return fields, None
    top = {"order": names}
    spec, members[SUM_MEMBER] = fieldcodec.encode_plane(sum(potentials.values()), lossless=True)
    top["sum"] = dict(spec, member=SUM_MEMBER)
    if len(names) == 2:
        spec, members[FINE_MEMBER] = fieldcodec.encode_plane(
            potentials[names[0]], lossless=quality >= 100, quality=quality)
        top["split"] = dict(spec, member=FINE_MEMBER)
    base = None
    for name in names:
        boundary = pvg.fields[name].boundary
        if boundary is None:
            continue
        if base is None:
            from ..rasterize import rasterize_base
            base = rasterize_base(pvg)
        rule = fieldcodec.boundary_rule(boundary, potentials[name], *base)
        if rule is None:
            member = f"fields/{name}_boundary.npy"
            members[member] = quantize(boundary, BOUNDARY_STEP)
            rule = {"array": member, "step": BOUNDARY_STEP}
        fields[name]["boundary"] = rule
    return fields, top


def save(pvg: HierarchicalPVG, path, *, quality: int = fieldcodec.DEFAULT_QUALITY) -> None:
    """Write ``pvg`` to ``path`` atomically (temporary file, then rename).

    Parameters
    ----------
    pvg : HierarchicalPVG
    path : str or path-like
        Destination; an existing file is replaced only once the new one is
        complete.
    quality : int, 1..100
        WebP quality of the split between the fine and residual fields
        (100: lossless at 8 bits).  It changes neither the base + top render
        nor the render of all levels, which are lossless (module docstring).
    """
    if not isinstance(pvg, HierarchicalPVG):
        raise InputError(f"save() needs a HierarchicalPVG, got {type(pvg).__name__}")
    if isinstance(quality, bool) or not isinstance(quality, (int, np.integer)) or not 1 <= quality <= 100:
        raise InputError(f"quality must be an integer from 1 to 100, got {quality!r}")
    arrays: dict = {}
    try:
        # without the encoder's check for reference cycles (1.4 of its 9 ms at
        # 1 Mpx): the manifest is a tree built here but for the metadata, and
        # a cycle there recurses until the error below, which looks at it again
        text = json.dumps(manifest_of(pvg, arrays, int(quality)), allow_nan=False,
                          separators=(",", ":"), check_circular=False)
    except (TypeError, ValueError) as exc:
        raise InputError(f"the PVG's metadata cannot be stored as JSON: {exc}") from None
    except RecursionError:
        _metadata_error(pvg.metadata)
    atomic_write(path, lambda handle: write_zip(handle, text, arrays))


def _metadata_error(metadata):
    """Raise the InputError of metadata that made the JSON encoder recurse too
    deeply: a reference cycle (the checking encoder names it) or deep nesting."""
    try:
        json.dumps(metadata, allow_nan=False)
    except ValueError as exc:
        raise InputError(f"the PVG's metadata cannot be stored as JSON: {exc}") from None
    except RecursionError:
        pass
    raise InputError("the PVG's metadata nests too deeply to be stored as JSON") from None


def write_zip(handle, manifest_text: str, arrays: dict):
    """Write the ``.pvg`` container: the manifest and the array members, to ``handle``."""
    with zipfile.ZipFile(handle, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.writestr(MANIFEST, manifest_text, compresslevel=MANIFEST_COMPRESSION)
        for member, array in arrays.items():
            if isinstance(array, bytes):  # an image codec's output (deflated if not compressed)
                raw = array[:6] == b"\x93NUMPY"
                zf.writestr(member, array,
                            compress_type=zipfile.ZIP_DEFLATED if raw else zipfile.ZIP_STORED)
                continue
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.ascontiguousarray(array), allow_pickle=False)
            zf.writestr(member, buffer.getvalue())


# ------------------------------------------------------------------ load
def load(path) -> HierarchicalPVG:
    """Read a ``.pvg`` file written by :func:`save`.

    Raises
    ------
    PVGFormatError
        If the file is not a valid ``.pvg`` (empty, truncated, not a zip,
        unknown format or version, missing or inconsistent members, arrays of
        the wrong shape or dtype, absurd sizes, invalid primitives).
    FileNotFoundError
        If ``path`` does not exist.
    """
    path = as_path(path, "load() path")
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.is_dir():
        raise PVGFormatError(f"{path} is a folder, not a .pvg file")
    if path.stat().st_size == 0:
        raise PVGFormatError(f"{path} is empty, not a .pvg file")
    try:
        with zipfile.ZipFile(path) as zf:
            return _load_zip(zf, path)
    except PVGFormatError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError,
            NotImplementedError, RuntimeError) as exc:
        raise PVGFormatError(f"{path} is not a readable .pvg file (damaged or not a zip container: {exc})") from None


def _load_zip(zf: zipfile.ZipFile, path) -> HierarchicalPVG:
    check_members(zf, path)
    manifest = read_manifest(zf)
    if manifest.get("format") != FORMAT_NAME:
        raise PVGFormatError(f"not a pvgcl file: format is {manifest.get('format')!r}, expected {FORMAT_NAME!r}")
    version = check_version(manifest.get("version"), READABLE_VERSIONS)
    check_size_types(manifest.get("width"), manifest.get("height"))
    try:
        width, height = check_size(manifest.get("width"), manifest.get("height"))
    except InputError as exc:
        raise PVGFormatError(f"invalid size in the manifest: {exc}") from None
    pvg = HierarchicalPVG(width, height)
    curves, regions = manifest.get("curves", []), manifest.get("regions", [])
    fields, metadata = manifest.get("fields", {}), manifest.get("metadata", {})
    for name, value, kind in (("curves", curves, list), ("regions", regions, list),
                              ("fields", fields, dict), ("metadata", metadata, dict)):
        if not isinstance(value, kind):
            raise PVGFormatError(f"manifest entry {name!r} must be a JSON {'array' if kind is list else 'object'}")
    check_counts(curves, regions)
    pvg.metadata = metadata
    for i, c in enumerate(curves):
        with _context(f"curve {i}"):
            _require_keys(c, ("points", "left", "right"))
            pvg.add_curve(c["points"], c["left"], c["right"], label=c.get("label"),
                          in_mask=c.get("in_mask", True), side_labels=c.get("side_labels"))
    for i, r in enumerate(regions):
        with _context(f"region {i}"):
            profile = r.get("profile", "mesa")          # version-1 files: the paper's mesa
            _require_keys(r, ("polygon", "amplitude" if profile == "soft" else "laplacian", "kind"))
            strength = {"amplitude": r["amplitude"], "feather": r.get("feather")} \
                if profile == "soft" else {"laplacian": r["laplacian"]}
            pvg.add_region(r["polygon"], kind=r["kind"], blend=r.get("blend"),
                           opacity=r.get("opacity", 1.0), holes=r.get("holes") or None,
                           delta=r.get("delta"), label=r.get("label"), origin=r.get("origin"),
                           profile=profile, **strength)
    for name in fields:
        if name not in FIELD_NAMES:
            raise PVGFormatError(f"unknown field {name!r}; fields are {', '.join(FIELD_NAMES)}")
    if version == 1:
        _load_fields_v1(zf, pvg, fields)
    else:
        _load_fields_v2(zf, pvg, fields, manifest.get("top"))
    return pvg


def level_bytes(path) -> dict:
    """Bytes of a ``.pvg`` per level: ``{"base", "middle", "top", "other"}``.

    ``base`` and ``middle`` are the curves' and regions' manifest entries,
    deflated on their own as the file deflates the manifest; ``top`` is the
    field members plus their manifest entries; ``other`` the rest (metadata,
    zip headers), so the four add up to the file size.
    """
    with zipfile.ZipFile(path) as zf:
        check_members(zf, path)
        manifest = read_manifest(zf)
        members = sum(i.compress_size for i in zf.infolist() if i.filename.startswith("fields/"))

    def deflated(*keys):
        text = json.dumps([manifest.get(k) for k in keys], separators=(",", ":"))
        return len(zlib.compress(text.encode("utf-8"), MANIFEST_COMPRESSION))

    sizes = {"base": deflated("curves"), "middle": deflated("regions"),
             "top": members + deflated("fields", "top")}
    sizes["other"] = max(0, Path(path).stat().st_size - sum(sizes.values()))
    return sizes


def _load_fields_v1(zf, pvg, fields):
    height, width = pvg.shape
    for name, spec in fields.items():
        with _context(f"field {name!r}"):
            _require_keys(spec, ("array", "step", "mean"))
            q = _read_field_array(zf, spec["array"], (height, width, 3))
            step, mean = spec["step"], _mean(spec["mean"])
            if not isinstance(step, (int, float)) or not 0 < step < 1:
                raise PVGFormatError(f"invalid quantization step {step!r}")
            boundary = spec.get("boundary")
            if boundary is not None:
                boundary = _grid_boundary(zf, boundary, (height, width, 3))
            pvg.set_field(name, decode_field(q, mean, step), boundary=boundary,
                          enabled=spec.get("enabled", True), coefficient=spec.get("coefficient", 1.0))


def _mean(value):
    mean = np.asarray(value, dtype=np.float64) if isinstance(value, list) else None
    if mean is None or mean.shape != (3,) or not np.all(np.isfinite(mean)):
        raise PVGFormatError("'mean' must be three finite numbers")
    return mean


def _grid_boundary(zf, spec, shape):
    _require_keys(spec, ("array", "step"))
    b_step = spec["step"]
    if not isinstance(b_step, (int, float)) or not 0 < b_step < 1:
        raise PVGFormatError(f"invalid boundary quantization step {b_step!r}")
    return dequantize(_read_field_array(zf, spec["array"], shape), b_step).astype(np.float32)


def _plane(zf, spec, shape):
    _require_keys(spec, ("member", "codec", "step", "offset"))
    if not isinstance(spec["member"], str):
        raise PVGFormatError("'member' must name a member of the file")
    data = read_member(zf, spec["member"], int(np.prod(shape)) * 8 + 4096)
    return fieldcodec.decode_plane(spec, data, shape)


def _load_fields_v2(zf, pvg, fields, top):
    if not fields:
        return
    shape = pvg.shape + (3,)
    with _context("top level"):
        _require_keys(top, ("order", "sum"))
        order = top["order"]
        if not isinstance(order, list) or sorted(order) != sorted(fields) or len(order) > 2:
            raise PVGFormatError(f"'order' {order!r} does not list the fields {sorted(fields)}")
        potentials = {order[-1]: _plane(zf, top["sum"], shape)}
        if len(order) == 2:
            _require_keys(top, ("split",))
            potentials[order[0]] = _plane(zf, top["split"], shape)
            potentials[order[1]] -= potentials[order[0]]
    base = []

    def curves_base():
        if not base:
            from ..rasterize import rasterize_base
            base.extend(rasterize_base(pvg))
        return base

    for name in order:
        spec = fields[name]
        with _context(f"field {name!r}"):
            _require_keys(spec, ("mean",))
            p = potentials[name]
            f = fieldcodec.laplacian(p)
            fieldcodec.add_constant(f, _mean(spec["mean"]), out=f)
            boundary = spec.get("boundary")
            if isinstance(boundary, dict) and "rule" in boundary:
                from ..vectorization.fields import nearest_fill
                boundary = fieldcodec.apply_rule(boundary, p, curves_base, nearest_fill)
            elif boundary is not None:
                boundary = _grid_boundary(zf, boundary, shape)
            freeze(f, boundary, p)      # fresh arrays: the Field keeps them without copies
            pvg.set_field(name, f, boundary=boundary, potential=p,
                          enabled=spec.get("enabled", True), coefficient=spec.get("coefficient", 1.0))


class _context:
    """Turn model validation errors into format errors that say where."""

    def __init__(self, where):
        self.where = where

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is None:
            return False
        if isinstance(exc, (PVGFormatError, InputError, TypeError, ValueError, AttributeError, KeyError,
                            OverflowError)):
            raise PVGFormatError(f"{self.where}: {exc}") from None
        return False


def _require_keys(entry, keys):
    if not isinstance(entry, dict):
        raise PVGFormatError(f"must be a JSON object, got {type(entry).__name__}")
    missing = [k for k in keys if k not in entry]
    if missing:
        raise PVGFormatError(f"missing {', '.join(map(repr, missing))}")


def _read_field_array(zf: zipfile.ZipFile, member, shape) -> np.ndarray:
    if not isinstance(member, str):
        raise PVGFormatError("'array' must name a member of the file")
    expected_items = int(np.prod(shape))
    limit = expected_items * 4 + 4096
    try:
        info = zf.getinfo(member)
    except KeyError:
        raise PVGFormatError(f"the file has no {member} member") from None
    if info.file_size > limit:
        raise PVGFormatError(f"{member} declares {info.file_size} bytes, too many for a {shape} field")
    with zf.open(info) as handle:
        try:
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                header = np.lib.format.read_array_header_1_0(handle)
            elif version in ((2, 0), (3, 0)):
                header = np.lib.format.read_array_header_2_0(handle)
            else:
                raise PVGFormatError(f"{member} has an unsupported .npy version {version}")
        except ValueError as exc:
            raise PVGFormatError(f"{member} is not a valid .npy array: {exc}") from None
        array_shape, fortran, dtype = header
        if dtype.hasobject:
            raise PVGFormatError(f"{member} holds Python objects (a pickle); only integer arrays are allowed")
        if dtype not in _FIELD_DTYPES:
            raise PVGFormatError(f"{member} has dtype {dtype}; expected little-endian int16 or int32")
        if tuple(array_shape) != tuple(shape):
            raise PVGFormatError(f"{member} has shape {tuple(array_shape)}, the manifest says {tuple(shape)}")
        if fortran:
            raise PVGFormatError(f"{member} is stored in Fortran order; expected C order")
        nbytes = expected_items * dtype.itemsize
        data = handle.read(nbytes)
    if len(data) != nbytes:
        raise PVGFormatError(f"{member} is truncated: {len(data)} of {nbytes} bytes")
    return np.frombuffer(data, dtype=dtype).reshape(shape)
