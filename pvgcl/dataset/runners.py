"""Where a dataset run's images are vectorized: local worker processes or Dask.

Both runners call ``on_record(record)`` once per task, in completion order.
On the first Ctrl-C they call ``on_interrupt()``, submit nothing more and
let the images in progress finish; a second Ctrl-C aborts at once.  They
return the tasks never run.
"""
from __future__ import annotations

import multiprocessing
import os
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from . import worker

#: Tasks queued per worker beyond the one it runs (keeps workers busy, Ctrl-C quick).
QUEUE_PER_WORKER = 1
#: A worker that dies takes its image to a retry; this many deaths make it a failure.
MAX_ATTEMPTS = 2


def _died(task, why) -> dict:
    return {"input": task.input, "output": task.output, "status": "failed",
            "error": f"the worker process died ({why}) on this image"}


class _Interrupts:
    """Counts Ctrl-Cs: the first stops submissions, the second propagates."""

    def __init__(self, on_interrupt):
        self.on_interrupt = on_interrupt
        self.stop = False

    def first(self):
        if self.stop:
            return False
        self.stop = True
        self.on_interrupt()
        return True


def run_local(tasks, settings, workers, on_record, on_interrupt, job=worker.process):
    """Run ``tasks`` on ``workers`` local processes (spawned, one Vectorizer each).

    A worker that dies (a crash, out of memory, a signal) breaks the pool:
    the images it had in flight are retried one at a time in a new pool, so
    the image that kills a worker is found and recorded as failed while the
    others are vectorized.  ``job(task, settings) -> record`` runs in the
    workers (an importable function).
    """
    context = multiprocessing.get_context("spawn")
    # spawned workers take the environment of the moment they start: the thread
    # limits must be read by OpenMP/BLAS/PoCL as they load
    saved = {k: os.environ.get(k) for k in worker.THREAD_VARIABLES}
    os.environ.update(worker.thread_environment(settings.get("threads") or 1))
    try:
        return _run_pool(context, tasks, settings, workers, on_record, on_interrupt, job)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _run_pool(context, tasks, settings, workers, on_record, on_interrupt, job):
    pending, suspects = deque(tasks), deque()
    attempts: dict = {}

    def new_pool():
        return ProcessPoolExecutor(workers, mp_context=context, initializer=worker.init_process,
                                   initargs=(settings,))

    pool = new_pool()
    inflight: dict = {}
    interrupts = _Interrupts(on_interrupt)
    try:
        while pending or suspects or inflight:
            limit = 1 if suspects else workers * (1 + QUEUE_PER_WORKER)
            queue = suspects if suspects else pending
            while queue and len(inflight) < limit and not interrupts.stop:
                task = queue.popleft()
                inflight[pool.submit(job, task, settings)] = task
            if not inflight:
                break
            try:
                done, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:
                if not interrupts.first():
                    raise
                continue
            broken = False
            for future in done:
                task = inflight.pop(future)
                try:
                    on_record(future.result())
                except BrokenProcessPool:
                    broken = True
                    attempts[task.input] = attempts.get(task.input, 0) + 1
                    if attempts[task.input] >= MAX_ATTEMPTS:
                        on_record(_died(task, "crashed twice"))
                    else:
                        suspects.append(task)
            if broken:
                for task in inflight.values():  # their futures are broken too
                    suspects.append(task)
                inflight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = new_pool()
    finally:
        pool.shutdown(wait=not inflight, cancel_futures=True)
    return [t for t in list(pending) + list(suspects)]


def _client(scheduler, client, workers, settings):
    """``(client, owned)``: the given client, one for an address, or a LocalCluster's."""
    from dask.distributed import Client, LocalCluster
    if client is not None:
        return client, None
    if scheduler == "local":
        import dask
        # Dask's statistical profiler samples every thread's stack every 10 ms:
        # measurable CPU on a machine with one core per worker
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None,
                                   env=worker.thread_environment(settings.get("threads") or 1))
        return Client(cluster), cluster
    return Client(scheduler), None


def run_dask(tasks, settings, on_record, on_interrupt, *, scheduler=None, client=None,
             workers=None):
    """Run ``tasks`` on a Dask distributed cluster.

    One Vectorizer per worker process (built on its first task).  When a
    worker dies, the scheduler reruns its tasks elsewhere (Dask's
    ``distributed.scheduler.allowed-failures`` times); a task that still
    fails is recorded as a worker crash.
    """
    from dask.distributed import as_completed
    client, cluster = _client(scheduler, client, workers, settings)
    pending = deque(tasks)
    interrupts = _Interrupts(on_interrupt)
    try:
        window = max(2, 2 * len(client.scheduler_info().get("workers", {})) or 2)
        futures = as_completed()
        by_key: dict = {}

        def submit():
            task = pending.popleft()
            future = client.submit(worker.process, task, settings, pure=False)
            by_key[future.key] = task
            futures.add(future)

        while pending and futures.count() < window:
            submit()
        iterator = iter(futures)
        while True:
            try:
                future = next(iterator)
            except StopIteration:
                break
            except KeyboardInterrupt:
                if not interrupts.first():
                    raise
                continue
            task = by_key.pop(future.key)
            try:
                on_record(future.result())
            except Exception as exc:  # noqa: BLE001 - KilledWorker and scheduler errors
                on_record(_died(task, f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
                                if str(exc) else type(exc).__name__))
            if pending and not interrupts.stop:
                submit()
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
    return list(pending)


def default_workers() -> int:
    """One worker per CPU core."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)
