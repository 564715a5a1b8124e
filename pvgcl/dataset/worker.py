"""One image of a dataset run, as a worker process (local or Dask) runs it.

Each worker process builds one :class:`~pvgcl.vectorization.Vectorizer`
(its OpenCL context and kernels) on its first task and keeps it; tasks carry
paths, and the worker reads the images itself.  :func:`process` never
raises for a bad image: it returns a report record with ``status`` ``"ok"``,
``"exists"`` (a whole output is already there) or ``"failed"``.
"""
from __future__ import annotations

import atexit
import gc
import json
import os
import signal
import sys
import threading
import time
import zipfile
import zlib
from pathlib import Path

from ..errors import PVGError

#: Environment variables that set the thread count of the libraries a worker uses.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "POCL_MAX_PTHREAD_COUNT")

_STATE: dict = {}
_LOCK = threading.Lock()

#: glibc's allocator in a worker: arrays up to MMAP_THRESHOLD bytes come from
#: the heap (a 1 Mpx float64 RGB image is 24 MiB) and up to TRIM_THRESHOLD
#: bytes of freed heap are kept, so that each image's arrays reuse the last
#: image's memory instead of fresh pages faulted in.  Dask's nannies start
#: their workers with MALLOC_TRIM_THRESHOLD_=65536, which also turns off
#: glibc's adaptive mmap threshold: every array of more than 128 KiB was then
#: a fresh mapping, and a Dask worker spent about twice a local worker's CPU
#: per image (a third of it in the kernel).  A local worker under glibc's
#: adaptive thresholds did better but still faulted in 7 000-8 400 pages per
#: 1 Mpx image, depending on the order of earlier frees; relaxed too, 320
#: (a worker's loop: system CPU 25-28 -> 5-9 ms, all CPU 827-852 -> 793-810 ms
#: per image).
MMAP_THRESHOLD = 32 * 2 ** 20     # glibc's largest
TRIM_THRESHOLD = 256 * 2 ** 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3   # mallopt parameters (malloc.h)


#: A worker's youngest-generation threshold of the cyclic garbage collector
#: (Python's default is 700 container allocations between passes).
GC_YOUNG_THRESHOLD = 7000


def quiet_collector() -> None:
    """Make the cyclic garbage collector cheaper for the rest of a worker's life.

    What exists once the Vectorizer is built (modules, the OpenCL context and
    its programs: about 50 000 objects) is never garbage: :func:`gc.freeze`
    moves it out of the collector's view, so its full passes no longer walk
    it; and the youngest generation is collected when
    :data:`GC_YOUNG_THRESHOLD` containers have been allocated, not 700 (the
    pipeline makes few reference cycles: it frees nearly everything by
    reference counts).  Measured on a worker's loop of 1 Mpx portraits: the
    collector's time 4.5-4.7 -> 1.0 ms CPU per image (gc.callbacks).
    """
    gc.freeze()
    _, middle, oldest = gc.get_threshold()
    gc.set_threshold(GC_YOUNG_THRESHOLD, middle, oldest)


def thread_environment(threads: int) -> dict:
    """The environment entries that give a worker ``threads`` threads per library."""
    return {name: str(int(threads)) for name in THREAD_VARIABLES}


def init_process(settings: dict) -> None:
    """Initializer of a local worker process.

    The parent handles Ctrl-C (it lets running images finish), so workers
    ignore SIGINT; on Linux a worker is killed when its parent dies (``kill
    -9`` of the run leaves no orphan still writing).  A worker leaves without
    the interpreter's teardown (:func:`_exit_at_once`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    _limit_threads(settings.get("threads"))
    # registered first, so it runs last: handlers registered later (pyopencl's) still run
    atexit.register(_exit_at_once)


def _exit_at_once() -> None:
    """The last exit handler of a local worker: flush the standard streams and
    end the process without tearing the interpreter down.

    The teardown (every module and array freed, then the libraries' static
    destructors) was 0.12 s of the 0.16 s that the end of a run waited for
    its two workers to exit.  By then the worker has sent its last result
    and multiprocessing has run its finalizers.  The exit status is 0: the
    pool watches its workers' sentinels, not their status, and a worker
    killed by a signal never gets here.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(0)


def _limit_threads(threads):
    if not threads:
        return
    import cv2
    cv2.setNumThreads(int(threads))


def relax_allocator() -> bool:
    """Set glibc's mmap and trim thresholds to :data:`MMAP_THRESHOLD` and
    :data:`TRIM_THRESHOLD` (see there); whether it did (never off glibc)."""
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                    and libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    except (OSError, AttributeError):
        return False


def vectorizer(settings: dict):
    """This process's Vectorizer for ``settings`` (built on first use)."""
    key = (settings.get("device"), settings.get("edge_model"))
    if _STATE.get("key") != key:
        from ..vectorization import Vectorizer
        _limit_threads(settings.get("threads"))
        relax_allocator()
        _STATE["vectorizer"] = Vectorizer(device=settings.get("device"),
                                          edge_model=settings.get("edge_model"))
        _STATE["key"] = key
        quiet_collector()
    return _STATE["vectorizer"]


def is_complete(path) -> bool:
    """Whether ``path`` is a whole ``.pvg``: a zip whose every member's CRC matches,
    with a pvgcl manifest of a readable version.  (Cheaper than decoding it; writes
    are atomic, so a file that is there was written whole.)"""
    from ..io.pvgfile import FORMAT_NAME, MANIFEST, READABLE_VERSIONS
    try:
        with zipfile.ZipFile(path) as zf:
            if zf.testzip() is not None:
                return False
            manifest = json.loads(zf.read(MANIFEST))
    except (OSError, zipfile.BadZipFile, zlib.error, KeyError, ValueError, EOFError):
        return False
    return (isinstance(manifest, dict) and manifest.get("format") == FORMAT_NAME
            and manifest.get("version") in READABLE_VERSIONS)


def _message(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, (PVGError, OSError)):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def process(task, settings: dict) -> dict:
    """Vectorize one task's image and save its ``.pvg``; returns its report record."""
    record = {"input": task.input, "output": task.output, "status": "failed", "error": None,
              "worker": f"{os.uname().nodename}:{os.getpid()}"}
    start, cpu = time.perf_counter(), time.process_time()
    try:
        if not settings.get("overwrite") and os.path.exists(task.output) \
                and is_complete(task.output):
            record["status"] = "exists"
            return record
        with _LOCK:  # one Vectorizer per process, one image at a time
            record.update(_vectorize(task, settings))
        record["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - a bad image is one report line, never an abort
        record["error"] = _message(exc)
    # The image's PVG is a reference cycle (its primitives name their owner),
    # which only the cyclic collector frees: collected now, its ~60 MB of
    # fields are reused by the next image instead of fresh memory faulted in
    # (the next fields stage 61-63 -> 32-40 ms CPU; the collection costs
    # 1.5 ms with the frozen objects out of its view, see quiet_collector)
    gc.collect()
    record["seconds"] = round(time.perf_counter() - start, 4)
    record["cpu_s"] = round(time.process_time() - cpu, 4)  # all threads of the worker
    record["max_rss_mib"] = round(_max_rss() / 2 ** 20, 1)
    return record


def _max_rss() -> int:
    """This process's peak resident memory in bytes (0 where unknown)."""
    try:
        import resource
    except ImportError:
        return 0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024  # KiB on Linux


def _vectorize(task, settings: dict) -> dict:
    from ..io.pvgfile import save
    vec = vectorizer(settings)
    Path(task.output).parent.mkdir(parents=True, exist_ok=True)
    pvg = vec.run(task.input, retouched=task.retouched, parsing=task.parsing)
    timings = {k: round(v, 4) for k, v in vec.timings.items()}
    t = time.perf_counter()
    save(pvg, task.output, quality=settings.get("quality", 90))
    timings["save"] = round(time.perf_counter() - t, 4)
    levels = settings.get("render")
    if levels:
        from ..io.images import write_image
        from ..renderer import render
        t = time.perf_counter()
        write_image(task.extras["render"], render(pvg, levels=levels, device=vec.ctx))
        timings["render"] = round(time.perf_counter() - t, 4)
    counts = pvg.counts()
    return {
        "width": pvg.width, "height": pvg.height, "timings": timings,
        "dc_pct": round(100 * pvg.metadata["vectorizer"]["dc_pixel_ratio"], 3),
        "curves": counts["dc"], "regions": {"hpr": counts["hpr"], "spr": counts["spr"]},
        "bytes": os.path.getsize(task.output), "device": vec.ctx.name,
        "retouched": "given" if task.retouched else "auto",
        "parsing": "given" if task.parsing else "coarse",
    }
