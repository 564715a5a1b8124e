"""Atomic file writes: nothing half-written, nothing lost.

A write goes to a hidden temporary file beside the target,
``.<name>.<pid>.<random>.tmp``, which is renamed over the target once
complete.  A writer killed before the rename (``kill -9``, power loss) leaves
its temporary behind; :func:`remove_stale_temporaries` removes those of one
target, and every :func:`atomic_write` calls it first.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from .._validate import as_path
from ..errors import InputError


def _target_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


#: Suffix of the temporaries.
TMP_SUFFIX = ".tmp"
#: A temporary whose writer is unknown (no pid in its name) is stale after this long.
STALE_SECONDS = 600.0


def remove_stale_temporaries(path) -> list:
    """Remove the temporaries that interrupted writes of ``path`` left behind.

    A temporary is stale when the process named in it no longer runs on
    this machine, or, for one without a process id, when it is older than
    :data:`STALE_SECONDS`.  A live writer's temporary is never touched.
    Failures to list or remove are ignored (this is housekeeping).

    Returns
    -------
    list of Path
        The files removed.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    prefix = f".{path.name}."
    removed = []
    try:
        candidates = [e for e in os.scandir(folder)
                      if e.name.startswith(prefix) and e.name.endswith(TMP_SUFFIX)]
    except OSError:
        return removed
    for entry in candidates:
        middle = entry.name[len(prefix):-len(TMP_SUFFIX)]
        pid_text = middle.split(".", 1)[0]
        try:
            if pid_text.isdigit() and "." in middle:
                stale = not _running(int(pid_text))
            else:
                stale = time.time() - entry.stat(follow_symlinks=False).st_mtime > STALE_SECONDS
            if stale and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True              # exists (another user's) or unknowable: keep it
    return True


def atomic_write(path, write) -> None:
    """Call ``write(binary_handle)`` on a temporary file beside ``path``, then rename it over ``path``.

    Nothing is left behind if ``write`` fails, and an existing ``path`` is
    untouched until the new content is complete on disk (``fsync`` before
    ``os.replace``).

    Raises
    ------
    InputError
        If the folder does not exist or the file cannot be written.
    """
    path = as_path(path, "the output")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {str(path)!r}: folder {str(folder)!r} does not exist")
    remove_stale_temporaries(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=TMP_SUFFIX,
                                   dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write {str(path)!r}: {exc}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp makes the file private (0600); give it the mode an ordinary
        # write would: the replaced file's, else 0666 less the umask.
        os.chmod(tmp, _target_mode(path))
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise InputError(f"cannot write {str(path)!r}: {exc}") from None
        raise
