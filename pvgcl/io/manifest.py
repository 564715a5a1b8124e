"""Bounded reading of a ``.pvg`` container and its JSON manifest.

A ``.pvg`` is a zip file from anyone, so nothing in it may decide how much
memory or time loading takes.  Before ``json.loads`` runs, the manifest's
decompressed size and an upper bound on its number of JSON values are
checked; while it runs, every number is checked (no integer of more than
:data:`MAX_INT_DIGITS` digits, no float that overflows to infinity, no
``NaN``/``Infinity``); after it, the nesting depth and the primitive counts
(:data:`pvgcl._validate.MAX_CURVES`, …) are checked before a single primitive
is built.  Every failure is a :class:`~pvgcl.errors.PVGFormatError` naming
the problem.
"""
from __future__ import annotations

import json
import re
import zipfile

import numpy as np

from .._validate import MAX_CURVES, MAX_REGIONS, MAX_VERTICES
from ..errors import PVGFormatError

MANIFEST = "manifest.json"
#: Largest decompressed manifest.  A vectorized 1024² portrait's manifest is
#: ~0.5 MB; 64 MiB leaves room for the largest grid (16384²) with curves and
#: regions of the same density, and bounds the parse to well under 1 GB.
MAX_MANIFEST_BYTES = 64 * 1024 * 1024
#: Largest number of JSON values (numbers, strings, arrays, objects, …) in a
#: manifest, bounded from its text before parsing.
MAX_JSON_VALUES = 4_000_000
#: Deepest nesting of arrays and objects (a manifest needs 5; metadata may
#: nest a little more).
MAX_JSON_DEPTH = 32
#: Longest JSON integer (digits); a larger one cannot be a count or a coordinate.
MAX_INT_DIGITS = 20
#: Manifests up to this size get their nesting bounded by counting brackets
#: (temporaries of ~5 bytes per manifest byte) before the exact walk.
BRACKET_SCAN_BYTES = 4 * 1024 * 1024
#: Most members a container may list.
MAX_MEMBERS = 64


def check_members(zf: zipfile.ZipFile, path) -> None:
    """Refuse containers with too many members or a member listed twice."""
    names = zf.namelist()
    if len(names) > MAX_MEMBERS:
        raise PVGFormatError(f"{path} has {len(names)} members, more than a .pvg holds")
    seen = set()
    for name in names:
        if name in seen:
            raise PVGFormatError(f"{path} lists the member {name!r} twice (a tampered or "
                                 "damaged container)")
        seen.add(name)


def read_member(zf: zipfile.ZipFile, name: str, limit: int) -> bytes:
    """The bytes of member ``name``, refusing more than ``limit`` (declared or actual)."""
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise PVGFormatError(f"the file has no {name} member") from None
    if info.file_size > limit:
        raise PVGFormatError(f"member {name} declares {info.file_size} bytes, more than the {limit} allowed")
    with zf.open(info) as handle:
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise PVGFormatError(f"member {name} is larger than the {limit} bytes allowed")
    return data


def read_manifest(zf: zipfile.ZipFile) -> dict:
    """Parse the manifest of an open container, within the limits above.

    Returns
    -------
    dict
        The manifest object (not yet checked beyond being JSON within limits).
    """
    data = read_member(zf, MANIFEST, MAX_MANIFEST_BYTES)
    # Every value but the first follows a ',' or opens with '[' / '{' / ':'
    # (counted inside strings too: an upper bound).
    bound = data.count(b",") + data.count(b"[") + data.count(b"{") + data.count(b":") + 1
    if bound > MAX_JSON_VALUES:
        raise PVGFormatError(f"the manifest holds up to {bound} JSON values, more than the "
                             f"{MAX_JSON_VALUES} allowed")
    # The hooks can only refuse a literal when the text holds a run of digits
    # that long or (floats) a 3-digit exponent: below 1e(MAX_INT_DIGITS + 99) a
    # float is finite.  Without them the C parser gives the same values.
    long_digits = re.search(rb"\d{%d}" % (MAX_INT_DIGITS + 1), data) is not None
    big_exponent = long_digits or re.search(rb"[eE][-+]?\d{3}", data) is not None
    try:
        manifest = json.loads(data.decode("utf-8"), parse_int=_parse_int if long_digits else None,
                              parse_float=_parse_float if big_exponent else None,
                              parse_constant=_parse_constant)
    except RecursionError:
        raise PVGFormatError("the manifest nests arrays or objects too deeply") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PVGFormatError(f"the manifest is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict):
        raise PVGFormatError("the manifest must be a JSON object")
    # The bracket count (fast, an upper bound of the nesting) on manifests of
    # a usual size; beyond it, or when the bound is too deep, the exact walk.
    if len(data) > BRACKET_SCAN_BYTES or _bracket_depth(data) > MAX_JSON_DEPTH:
        _check_depth(manifest)
    return manifest


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise PVGFormatError(f"the manifest holds an integer of {len(text)} digits "
                             f"(at most {MAX_INT_DIGITS} allowed)")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if value in (float("inf"), float("-inf")):
        raise PVGFormatError(f"the manifest holds a number too large for a float: {text[:40]}")
    return value


def _parse_constant(text: str):
    raise PVGFormatError(f"the manifest holds {text}, which is not a JSON number")


#: A JSON string literal (the manifest has parsed, so every literal is well formed).
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')


def _bracket_depth(data: bytes) -> int:
    """Deepest ``[``/``{`` nesting of valid JSON text, strings left out (an upper
    bound of the parsed value's depth: empty containers count here too)."""
    text = np.frombuffer(_JSON_STRING.sub(b"", data), np.uint8)
    step = (text == ord("[")).astype(np.int32) + (text == ord("{"))
    step -= (text == ord("]")) + (text == ord("}"))
    return int(np.cumsum(step).max(initial=0))


def _check_depth(value) -> None:
    """Refuse nesting deeper than :data:`MAX_JSON_DEPTH` (iteratively: no recursion)."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise PVGFormatError(f"the manifest nests arrays or objects more than "
                                 f"{MAX_JSON_DEPTH} levels deep")
        children = item.values() if isinstance(item, dict) else item
        stack.extend((child, depth + 1) for child in children
                     if isinstance(child, (dict, list)) and child)


def check_version(version, supported) -> int:
    """``version`` as an int among ``supported`` (a JSON ``true`` or ``1.0`` is not a version)."""
    if type(version) is not int or version not in supported:
        expected = ", ".join(str(v) for v in supported)
        raise PVGFormatError(f"unsupported .pvg version {version!r}; this pvgcl reads version "
                             f"{expected}")
    return version


def check_size_types(width, height) -> None:
    """The grid size must be JSON integers (not ``true``, ``64.0`` or ``"64"``);
    :func:`pvgcl._validate.check_size` checks the range."""
    if type(width) is not int or type(height) is not int:
        raise PVGFormatError(f"width and height must be JSON integers, got {width!r}×{height!r}")


def check_counts(curves, regions) -> None:
    """Refuse more curves, regions or vertices than the documented limits,
    before any primitive is built (``curves``, ``regions``: the manifest's lists)."""
    if len(curves) > MAX_CURVES:
        raise PVGFormatError(f"the file has {len(curves)} curves, more than the limit of {MAX_CURVES}")
    if len(regions) > MAX_REGIONS:
        raise PVGFormatError(f"the file has {len(regions)} regions, more than the limit of {MAX_REGIONS}")
    vertices = 0
    for entry in curves:
        vertices += _length(entry, "points")
    for entry in regions:
        vertices += _length(entry, "polygon")
        holes = entry.get("holes") if isinstance(entry, dict) else None
        if isinstance(holes, list):
            vertices += sum(len(h) for h in holes if isinstance(h, list))
    if vertices > MAX_VERTICES:
        raise PVGFormatError(f"the file has {vertices} vertices, more than the limit of {MAX_VERTICES}")


def _length(entry, key) -> int:
    value = entry.get(key) if isinstance(entry, dict) else None
    return len(value) if isinstance(value, list) else 0
