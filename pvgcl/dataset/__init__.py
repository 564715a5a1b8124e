"""Dataset runs: many portraits → ``.pvg`` files, resumable and parallel.

>>> from pvgcl.dataset import vectorize_dataset
>>> summary = vectorize_dataset(["photos/"], "out/", workers=2)   # doctest: +SKIP

- **Inputs**: files, folders (recursive), globs, ``@list.txt``
  (:mod:`.inputs`); outputs mirror the inputs' relative paths as ``.pvg``.
- **Resume**: an output that is already a whole ``.pvg`` counts as done
  (:func:`.worker.is_complete`); temporary files left by a killed run are
  removed first; ``overwrite=True`` redoes everything.  One run at a time
  per output folder (a lock file, removed when the run ends).
- **Workers**: local processes (``workers=N``, each with one Vectorizer and
  OpenCL context, threads per library limited to cores / N), or Dask
  (``client=``, ``scheduler="ADDRESS"`` or ``"local"`` for a LocalCluster).
  Workers get paths, not images.
- **Failures** are report lines, never an abort; ``OUTDIR/report.jsonl``
  (:mod:`.report`) has one line per image and a summary per run.
"""
from __future__ import annotations

import fcntl
import os
import sys
import time
from pathlib import Path

from ..errors import InputError
from . import inputs as _inputs
from . import report as _report
from . import runners, worker

LOCK_NAME = ".pvgcl-batch.lock"
TEMP_SUFFIX = ".tmp"

__all__ = ["vectorize_dataset", "remove_temporary_files"]


def remove_temporary_files(out_dir) -> int:
    """Delete the temporary files of interrupted atomic writes under ``out_dir``
    (``.NAME.XXXX.tmp`` beside ``NAME``); returns how many."""
    removed = 0
    for root, _, files in os.walk(out_dir):
        for name in files:
            if name.startswith(".") and name.endswith(TEMP_SUFFIX) and name != LOCK_NAME:
                try:
                    os.unlink(os.path.join(root, name))
                    removed += 1
                except FileNotFoundError:
                    pass
    return removed


def _lock(out_dir: Path):
    """Hold the output folder's lock file; one run per folder.

    A finished run removes the file (:func:`_unlock`), so a run that opened
    it just before may lock a file no longer in the folder: it then opens
    the folder's current file again."""
    path = out_dir / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise InputError(f"another pvgcl batch is writing to {str(out_dir)!r}") from None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _unlock(out_dir: Path, fd: int) -> None:
    """Remove the lock file, then release it: a finished run leaves only its
    outputs and the report (a killed one leaves the file for the next run)."""
    try:
        os.unlink(out_dir / LOCK_NAME)
    except FileNotFoundError:
        pass
    os.close(fd)


def _progress(total: int, enabled):
    from tqdm import tqdm
    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, unit="img", disable=not enabled, dynamic_ncols=True,
                smoothing=0.1)


def _settings(workers, *, device, edge_model, quality, render, overwrite) -> dict:
    cores = runners.default_workers()
    return {"device": device, "edge_model": None if edge_model is None else str(edge_model),
            "quality": quality, "render": render, "overwrite": bool(overwrite),
            "threads": max(1, cores // max(1, workers))}


def _prepare(inputs, out_dir, retouched_dir, parsing_dir, render):
    tasks, problems = _inputs.expand_inputs(inputs, exclude=out_dir)
    for task in _inputs.assign_outputs(tasks, out_dir):
        problems.append({"input": task.input, "status": "failed",
                         "error": "its output name is taken by another input"})
        tasks.remove(task)
    for task in tasks:
        task.retouched = _inputs.find_companion(retouched_dir, task.rel)
        task.parsing = _inputs.find_companion(parsing_dir, task.rel)
        if render:
            task.extras["render"] = str(Path(task.output).with_suffix(f".{render}.png"))
    return tasks, problems


def vectorize_dataset(inputs, out_dir, *, workers=None, client=None, scheduler=None,
                      overwrite=False, retouched_dir=None, parsing_dir=None, device=None,
                      edge_model=None, quality=90, render=None, progress=None) -> dict:
    """Vectorize every image of ``inputs`` into ``out_dir``; returns the run's summary.

    Parameters
    ----------
    inputs : str or list of str
        Files, folders (searched recursively), globs, ``@list.txt``.
    out_dir : path-like
        Output folder (created); outputs mirror the inputs' relative paths.
    workers : int, optional
        Local worker processes (default: one per core), or the LocalCluster's
        workers with ``scheduler="local"``.
    client : dask.distributed.Client, optional
        Run on this Dask client's cluster.
    scheduler : str, optional
        A Dask scheduler address, or ``"local"`` to start a LocalCluster.
    overwrite : bool
        Redo images whose output exists.
    retouched_dir, parsing_dir : path-like, optional
        Folders parallel to the inputs with per-image retouches / label maps
        (same relative path, or the same stem with any image suffix).
    device, edge_model :
        As for :class:`pvgcl.Vectorizer`.
    quality : int
        ``.pvg`` split quality (:func:`pvgcl.save`).
    render : str, optional
        Also write a PNG render of these levels beside each output
        (``NAME.<levels>.png``).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).

    Returns
    -------
    dict
        The summary (also the report's last line): counts by status
        (``ok``, ``exists``, ``failed``, ``skipped``), ``images_per_s``,
        ``slowest``, ``errors`` grouped by message, and ``interrupted``.

    Raises
    ------
    InputError
        If ``out_dir`` cannot be created or another run holds it.
    KeyboardInterrupt
        After a Ctrl-C, once the images in progress are finished and reported.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {str(out_dir)!r}: {exc}") from None
    use_dask = client is not None or scheduler is not None
    workers = runners.default_workers() if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    lock = _lock(out_dir)
    report = None
    try:
        removed = remove_temporary_files(out_dir)
        tasks, problems = _prepare(inputs, out_dir, retouched_dir, parsing_dir, render)
        settings = _settings(workers, device=device, edge_model=edge_model, quality=quality,
                             render=render, overwrite=overwrite)
        report = _report.Report(out_dir)
        for record in problems:
            report.write(record)
        return _run(tasks, settings, report, workers, use_dask, client, scheduler, progress,
                    removed)
    finally:
        if report is not None:
            report.close()
        _unlock(out_dir, lock)


def _run(tasks, settings, report, workers, use_dask, client, scheduler, progress, removed):
    bar = _progress(len(tasks), progress)
    state = {"interrupted": False, "failed": 0}
    start = time.perf_counter()

    def on_record(record):
        report.write(record)
        state["failed"] += record["status"] == "failed"
        bar.update(1)
        bar.set_postfix(failed=state["failed"], refresh=False)

    def on_interrupt():
        state["interrupted"] = True
        bar.write("pvgcl batch: stopping after the images in progress (Ctrl-C again to abort)",
                  file=sys.stderr)

    try:
        if use_dask:
            runners.run_dask(tasks, settings, on_record, on_interrupt, scheduler=scheduler,
                             client=client, workers=workers)
        else:
            runners.run_local(tasks, settings, workers, on_record, on_interrupt)
    finally:
        bar.close()
        summary = _report.summarize(report.records, time.perf_counter() - start,
                                    interrupted=state["interrupted"],
                                    removed_temporary_files=removed,
                                    workers=None if use_dask else workers,
                                    runner="dask" if use_dask else "local processes")
        report.write({"summary": summary})
    if state["interrupted"]:
        raise KeyboardInterrupt
    return summary
