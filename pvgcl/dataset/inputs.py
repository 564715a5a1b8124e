"""What a dataset run works on: inputs expanded into one task per image.

An input is a file, a folder (searched recursively), a glob (``**``
allowed) or ``@list.txt`` (one file or folder per line, relative to the
current folder; blank lines and ``#`` comments skipped).  Each image's
output mirrors its path relative to its input's root (the folder, the
glob's fixed prefix, or the common folder of the files named) under the
output folder, with the suffix ``.pvg``.
"""
from __future__ import annotations

import glob
import os
from dataclasses import dataclass, field
from pathlib import Path

#: Files with these suffixes in a folder are vectorized; others are recorded as skipped.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")
_GLOB_CHARS = set("*?[")


@dataclass
class Task:
    """One image of a dataset run (paths as strings: tasks travel to workers)."""

    input: str
    rel: str
    output: str = ""
    retouched: str | None = None
    parsing: str | None = None
    extras: dict = field(default_factory=dict)


def _walk(folder: Path, exclude: Path | None):
    """Files under ``folder``, sorted, hidden names and ``exclude`` left out."""
    for root, dirs, files in os.walk(folder):
        root_path = Path(root)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and (exclude is None or (root_path / d).resolve() != exclude))
        for name in sorted(files):
            if not name.startswith("."):
                yield root_path / name


def _glob_root(pattern: str) -> Path:
    parts = Path(pattern).parts
    fixed = []
    for part in parts:
        if _GLOB_CHARS & set(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def _list_entries(spec: str):
    path = Path(spec[1:])
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read the list {str(path)!r}: {exc}") from None
    return [line.strip() for line in lines if line.strip() and not line.strip().startswith("#")]


def expand_inputs(inputs, exclude=None):
    """Expand input specs into ``(tasks, problems)``.

    Parameters
    ----------
    inputs : iterable of str or path-like
        Files, folders, globs, ``@list.txt``.
    exclude : path-like, optional
        A folder never searched (the output folder).

    Returns
    -------
    tasks : list of Task
        Images to vectorize (``output`` not yet set), each input once.
    problems : list of dict
        ``{"input", "status", "error"}``: ``"skipped"`` for a folder's
        non-image files, ``"failed"`` for an input that does not exist or an
        unreadable list.
    """
    exclude = None if exclude is None else Path(exclude).resolve()
    tasks, problems, seen = [], [], set()
    named = []   # files given by name or by a list: one root, their common folder

    def add(path: Path, root: Path):
        key = str(path.resolve())
        if key not in seen:
            seen.add(key)
            tasks.append(Task(input=str(path), rel=path.relative_to(root).as_posix()))

    def add_folder(folder: Path):
        for path in _walk(folder, exclude):
            if path.suffix.lower() in IMAGE_SUFFIXES:
                add(path, folder)
            else:
                problems.append({"input": str(path), "status": "skipped",
                                 "error": f"not an image file (suffix {path.suffix or 'none'!r})"})

    def add_one(spec: str):
        if _GLOB_CHARS & set(spec) and not os.path.exists(spec):
            matches = sorted(glob.glob(spec, recursive=True))
            if not matches:
                problems.append({"input": spec, "status": "failed", "error": "no file matches"})
            root = _glob_root(spec)
            for match in map(Path, matches):
                if match.is_dir():
                    add_folder(match)
                elif not match.name.startswith("."):
                    add(match, root)
        elif os.path.isdir(spec):
            add_folder(Path(spec))
        elif os.path.isfile(spec):
            named.append(Path(spec))
        else:
            problems.append({"input": spec, "status": "failed", "error": "no such file or folder"})

    for spec in map(str, inputs):
        if spec.startswith("@"):
            try:
                entries = _list_entries(spec)
            except ValueError as exc:
                problems.append({"input": spec, "status": "failed", "error": str(exc)})
                continue
            for entry in entries:
                add_one(entry)
        else:
            add_one(spec)
    if named:
        root = Path(os.path.commonpath([str(p.resolve().parent) for p in named]))
        for path in named:
            add(path.resolve(), root)
    return tasks, problems


def assign_outputs(tasks, out_dir):
    """Set each task's ``output`` (mirrored path, ``.pvg``); returns the tasks whose
    output collides with an earlier one's (``a.png`` and ``a.jpg`` in one folder
    become ``a.png.pvg`` and ``a.jpg.pvg`` instead; only exact duplicates collide)."""
    out_dir = Path(out_dir)
    stems: dict = {}
    for task in tasks:
        stems.setdefault(str(Path(task.rel).with_suffix("")), []).append(task)
    taken, collisions = set(), []
    for task in tasks:
        rel = Path(task.rel)
        name = rel.with_suffix(".pvg") if len(stems[str(rel.with_suffix(""))]) == 1 \
            else rel.with_name(rel.name + ".pvg")
        output = str(out_dir / name)
        if output in taken:
            collisions.append(task)
            continue
        taken.add(output)
        task.output = output
    return collisions


def find_companion(folder, rel: str):
    """The file in ``folder`` that goes with image ``rel``: the same relative path,
    else the same stem with any image suffix; None if there is none."""
    if folder is None:
        return None
    folder = Path(folder)
    exact = folder / rel
    if exact.is_file():
        return str(exact)
    stem = (folder / rel).with_suffix("")
    for suffix in IMAGE_SUFFIXES:
        for candidate in (stem.with_suffix(suffix), stem.with_suffix(suffix.upper())):
            if candidate.is_file():
                return str(candidate)
    return None
