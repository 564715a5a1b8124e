"""OpenCL device selection and the per-context program cache.

The default device is the first GPU of any platform, else the first CPU device
(PoCL from ``pocl-binary-distribution``), else whatever exists.  pyopencl's own
``PYOPENCL_CTX`` variable and an explicit ``device=`` argument override it.

Kernel sources are the ``.cl`` files of the top-level ``kernels/`` folder,
installed as the package ``pvgcl.kernels``.  Each program is built once per
context and per set of build options, then reused.
"""
from __future__ import annotations

import os
import re
import threading
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import DeviceError
from .pocl_target import retarget_unknown_cpu

try:  # pyopencl is a hard dependency, but give a readable message if broken
    import pyopencl as cl
except Exception as exc:  # pragma: no cover - exercised only on broken installs
    cl = None
    _IMPORT_ERROR = exc
else:
    _IMPORT_ERROR = None

#: Environment variable: set to ``1`` to take the GPU code paths on every
#: device (vector widths, no ``-DINLINE_VECTOR_OPS``, the generic median
#: filter), so that a CPU device such as PoCL tests them.
GPU_PATHS_ENV = "PVGCL_GPU_PATHS"
#: Environment variable: an upper bound on the work-group sizes pvgcl uses
#: (reductions, 2-D kernels, FLIP), as GPUs and their per-kernel limits
#: impose; tests run the kernels with small work-groups on PoCL through it.
MAX_WORK_GROUP_ENV = "PVGCL_MAX_WORK_GROUP"
#: pyopencl's switch that prints the compiler's log of every build; without
#: it pvgcl does not warn about a successful build's notes.
COMPILER_OUTPUT_ENV = "PYOPENCL_COMPILER_OUTPUT"

NO_PLATFORM_MESSAGE = (
    "no OpenCL platform found: install a CPU OpenCL driver with "
    "`pip install pocl-binary-distribution` (or a GPU vendor's OpenCL driver)"
)


def _require_cl():
    if cl is None:
        raise DeviceError(f"pyopencl cannot be imported ({_IMPORT_ERROR}); "
                          "reinstall it with `pip install pyopencl pocl-binary-distribution`")


def _platforms():
    _require_cl()
    try:
        platforms = cl.get_platforms()
    except cl.LogicError:  # PLATFORM_NOT_FOUND_KHR
        platforms = []
    if not platforms:
        raise DeviceError(NO_PLATFORM_MESSAGE)
    return platforms


def list_devices():
    """All OpenCL devices, as ``(index, platform_name, device)`` rows.

    ``index`` is ``"P:D"``, the form ``PYOPENCL_CTX`` and ``--device`` accept.
    """
    rows = []
    for p_index, platform in enumerate(_platforms()):
        try:
            devices = platform.get_devices()
        except cl.Error:
            devices = []
        for d_index, dev in enumerate(devices):
            rows.append((f"{p_index}:{d_index}", platform.name, dev))
    if not rows:
        raise DeviceError(NO_PLATFORM_MESSAGE)
    return rows


def describe(dev) -> str:
    """One line naming a device: type, name, compute units, memory."""
    kind = cl.device_type.to_string(dev.type).replace("ALL | ", "")
    return (f"{kind} {dev.name.strip()} ({dev.platform.name.strip()}), "
            f"{dev.max_compute_units} compute units, {dev.global_mem_size >> 20} MiB")


def _parse_index(text: str):
    """``"P:D"`` (or ``"P"``, device 0 of platform P) as the canonical ``"P:D"``;
    None when ``text`` is a name.

    Raises
    ------
    DeviceError
        For text with a colon that is not two non-negative indices (``a:b``,
        ``:``, ``0:0:0``, ``-1:-1``).
    """
    match = re.fullmatch(r"(\d{1,4})(?::(\d{1,4}))?", text)
    if match is not None:
        return f"{int(match.group(1))}:{int(match.group(2) or 0)}"
    if ":" in text or text.lstrip("-").isdigit():
        raise DeviceError(f"device {text!r} is not 'P:D' (a platform and a device index "
                          "from `pvgcl devices`), 'gpu', 'cpu' or part of a device name")
    return None


def _select(spec):
    """Resolve a device specification to a ``cl.Device``."""
    rows = list_devices()
    if spec is None:
        spec = os.environ.get("PYOPENCL_CTX") or None
    if spec is None:
        for wanted in (cl.device_type.GPU, cl.device_type.CPU):
            for _, _, dev in rows:
                if dev.type & wanted:
                    return dev
        return rows[0][2]
    if cl is not None and isinstance(spec, cl.Device):
        return spec
    text = str(spec).strip()
    lowered = text.lower()
    if lowered in ("gpu", "cpu"):
        wanted = cl.device_type.GPU if lowered == "gpu" else cl.device_type.CPU
        for _, _, dev in rows:
            if dev.type & wanted:
                return dev
        raise DeviceError(f"no OpenCL {lowered.upper()} device; available: "
                          + "; ".join(f"{i} {describe(d)}" for i, _, d in rows))
    index_spec = _parse_index(text)
    if index_spec is not None:
        for index, _, dev in rows:
            if index == index_spec:
                return dev
        raise DeviceError(f"no OpenCL device {index_spec}; available: "
                          + "; ".join(f"{i} {describe(d)}" for i, _, d in rows))
    for _, _, dev in rows:
        if lowered in dev.name.lower():
            return dev
    raise DeviceError(f"no OpenCL device matches {text!r}; available: "
                      + "; ".join(f"{i} {describe(d)}" for i, _, d in rows))


def kernel_source(name: str) -> str:
    """The text of ``kernels/<name>.cl`` (installed or in a source checkout)."""
    filename = f"{name}.cl"
    # A source checkout's own kernels come first, so that an editable install
    # (or PYTHONPATH pointing at another checkout) never pairs this package's
    # host code with another tree's kernels.
    path = Path(__file__).resolve().parent.parent / "kernels" / filename
    if path.is_file():
        return path.read_text()
    try:
        path = resources.files("pvgcl.kernels") / filename
        if path.is_file():
            return path.read_text()
    except ModuleNotFoundError:
        pass
    raise DeviceError(f"kernel source {filename} not found (broken installation)")


@dataclass(eq=False)
class DeviceContext:
    """An OpenCL context, one in-order queue and the programs built for it.

    Attributes
    ----------
    device : pyopencl.Device
    context : pyopencl.Context
    queue : pyopencl.CommandQueue
    """

    device: object
    context: object
    queue: object
    _programs: dict = field(default_factory=dict, repr=False)
    _kernels: dict = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def name(self) -> str:
        return describe(self.device)

    @property
    def is_gpu(self) -> bool:
        """Whether the device is a GPU."""
        return bool(self.device.type & cl.device_type.GPU)

    @property
    def gpu_code_paths(self) -> bool:
        """Whether pvgcl takes its GPU code paths here (vector widths, vector
        built-ins, kernel variants): on a GPU, or on any device when
        ``PVGCL_GPU_PATHS=1`` (:data:`GPU_PATHS_ENV`) asks for them."""
        return self.is_gpu or os.environ.get(GPU_PATHS_ENV, "").strip() not in ("", "0")

    @property
    def max_work_group_size(self) -> int:
        """The device's work-group size limit, lowered to
        ``PVGCL_MAX_WORK_GROUP`` (:data:`MAX_WORK_GROUP_ENV`) when that is set."""
        limit = int(self.device.max_work_group_size)
        text = os.environ.get(MAX_WORK_GROUP_ENV, "").strip()
        if text:
            try:
                cap = int(text)
            except ValueError:
                raise DeviceError(f"{MAX_WORK_GROUP_ENV} must be a positive integer, "
                                  f"got {text!r}") from None
            if cap < 1:
                raise DeviceError(f"{MAX_WORK_GROUP_ENV} must be a positive integer, got {cap}")
            limit = min(limit, cap)
        return limit

    def kernel_work_group_limit(self, kernels) -> int:
        """The largest work-group every one of ``kernels`` launches with here.

        ``CL_KERNEL_WORK_GROUP_SIZE`` of each kernel (register use makes it
        smaller than the device's limit on some GPUs), at most
        :attr:`max_work_group_size`.
        """
        info = cl.kernel_work_group_info.WORK_GROUP_SIZE
        return min([self.max_work_group_size]
                   + [int(kernel.get_work_group_info(info, self.device)) for kernel in kernels])

    def program(self, name: str, options: tuple = (), inline_vector_ops: bool | None = None):
        """The built program for ``kernels/<name>.cl``, compiled once per options.

        ``options`` are OpenCL build options such as ``("-DRADIUS=10",)``.
        ``inline_vector_ops`` (default: off on the GPU code paths, see
        :attr:`gpu_code_paths`) adds
        ``-DINLINE_VECTOR_OPS``, with which the kernels write vector loads,
        stores, select, min/max and shuffles as clang vector expressions:
        PoCL calls its built-ins (vloadN, select, fmax, ...) out of line, which
        made memory-bound kernels instruction-bound; GPU compilers inline
        them, and there the kernels use the standard built-ins.
        """
        if inline_vector_ops is None:
            inline_vector_ops = not self.gpu_code_paths
        options = tuple(options) + (("-DINLINE_VECTOR_OPS",) if inline_vector_ops else ())
        key = (name, options)
        with self._lock:
            prog = self._programs.get(key)
            if prog is None:
                source = kernel_source(name)
                try:
                    with warnings.catch_warnings():
                        if not os.environ.get(COMPILER_OUTPUT_ENV):
                            # A successful build's log holds only the compiler's
                            # notes (PoCL's CPU targets: the vector ABI), which
                            # pyopencl turns into a warning on every build; its
                            # own switch shows them again.
                            warnings.simplefilter("ignore", cl.CompilerWarning)
                        prog = cl.Program(self.context, source).build(options=list(options))
                except cl.RuntimeError as exc:
                    raise DeviceError(f"building kernels/{name}.cl for {self.name} failed:\n{exc}") from None
                self._programs[key] = prog
        return prog

    def kernel(self, program_name: str, kernel_name: str, options: tuple = ()):
        """The kernel object ``kernel_name`` of a program, created once and reused.

        A kernel object carries its arguments, so share one only within a
        thread (pvgcl launches from the calling thread only).
        """
        key = (program_name, tuple(options), kernel_name)
        kern = self._kernels.get(key)
        if kern is None:
            kern = cl.Kernel(self.program(program_name, options), kernel_name)
            self._kernels[key] = kern
        return kern

    # -- buffer helpers: thin wrappers so host code reads as data movement --
    def to_device(self, array: np.ndarray):
        """Upload a contiguous copy of ``array``; returns a ``pyopencl.array.Array``."""
        import pyopencl.array as cla
        return cla.to_device(self.queue, np.ascontiguousarray(array))

    def empty(self, shape, dtype=np.float32):
        import pyopencl.array as cla
        return cla.empty(self.queue, shape, dtype)

    def zeros(self, shape, dtype=np.float32):
        """A device array of zeros (filled by :meth:`fill`)."""
        return self.fill(self.empty(shape, dtype), 0)

    def fill(self, array, value):
        """Set every element of a device array to ``value``; returns the array.

        Through ``clEnqueueFillBuffer``: pyopencl's ``Array.fill`` kernel took
        12 ms for 12 MB on PoCL, the fill command ~1 ms."""
        if array.nbytes:
            cl.enqueue_fill_buffer(self.queue, array.base_data, array.dtype.type(value),
                                   array.offset, array.nbytes)
        return array


_CONTEXTS: dict = {}
_CONTEXTS_LOCK = threading.Lock()


def get_context(device=None) -> DeviceContext:
    """The shared :class:`DeviceContext` for a device specification.

    Parameters
    ----------
    device : None, str, int, pyopencl.Device or DeviceContext
        ``None`` picks the default (``PYOPENCL_CTX`` if set, else the first
        GPU, else the first CPU).  A string is ``"P:D"`` (platform and device
        index as listed by ``pvgcl devices``), ``"gpu"``, ``"cpu"`` or part
        of a device name.

    Raises
    ------
    DeviceError
        If no OpenCL platform exists or nothing matches ``device``.
    """
    if isinstance(device, DeviceContext):
        return device
    dev = _select(device)
    key = dev.int_ptr
    with _CONTEXTS_LOCK:
        ctx = _CONTEXTS.get(key)
        if ctx is None:
            retarget_unknown_cpu(dev)
            context = cl.Context([dev])
            queue = cl.CommandQueue(context)
            ctx = DeviceContext(dev, context, queue)
            _CONTEXTS[key] = ctx
    return ctx
