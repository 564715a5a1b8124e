"""Let PoCL build kernels on x86 CPUs newer than its LLVM.

``pocl-binary-distribution`` 3.0 links LLVM 14, which does not know CPUs
released after it (AMD Zen 4 and Zen 5, recent Intel cores).  For those,
LLVM names the host CPU ``"generic"``, PoCL passes ``-target-cpu generic``
to its compiler, and every ``clBuildProgram`` fails with *unknown target CPU
'generic'* (pocl/pocl#1049).  PoCL 3.0 has no setting that overrides the
name, so :func:`retarget_unknown_cpu` replaces it, in this process's PoCL
device record, by the LLVM 14 CPU whose instruction sets the host has (read
from ``/proc/cpuinfo``), the one matching the kernel library variant PoCL
picked from the same flags.

The record is only touched where it is recognised exactly: a PoCL CPU device
on x86-64 whose record holds a pointer to its target triple
(``"x86_64-..."``) immediately followed by a pointer to ``"generic"``, both
inside readable memory.  Anything else is left alone.
"""
from __future__ import annotations

import bisect
import ctypes
import platform as _platform
import threading

#: LLVM 14 CPU names, best first, with the /proc/cpuinfo flags each needs;
#: PoCL's x86 kernel library variants are built for the same CPUs.
CPU_BY_FLAGS = (
    ("skylake-avx512", {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}),
    ("haswell", {"avx2", "fma", "bmi1", "bmi2", "f16c", "movbe"}),
    ("sandybridge", {"avx", "sse4_2", "popcnt"}),
    ("nehalem", {"sse4_2", "popcnt"}),
    ("x86-64", set()),
)
UNRECOGNISED_CPU = b"generic"
#: How far into the device record the pointers are looked for (bytes).
RECORD_SCAN_BYTES = 4096
POINTER_BYTES = 8

_names: dict = {}          # keeps the replacement strings alive
_lock = threading.Lock()


def cpu_name(flags: set) -> str:
    """The first LLVM 14 CPU of :data:`CPU_BY_FLAGS` whose flags are all in ``flags``."""
    for name, needed in CPU_BY_FLAGS:
        if needed <= flags:
            return name
    return "x86-64"


def _host_flags() -> set:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _readable_ranges():
    """``(starts, ends)`` of this process's readable mappings, by start."""
    ranges = []
    with open("/proc/self/maps", encoding="ascii") as f:
        for line in f:
            span, perms = line.split()[:2]
            if perms.startswith("r"):
                ranges.append(tuple(int(x, 16) for x in span.split("-")))
    ranges.sort()
    return [lo for lo, _ in ranges], [hi for _, hi in ranges]


def _is_readable(ranges, address: int, size: int) -> bool:
    """Whether ``size`` bytes at ``address`` lie in one readable mapping.

    Mappings do not overlap, so only the last one starting at or before
    ``address`` can hold it: a bisection, not a scan (the record scan asks
    ~1500 times, and a process with numpy, OpenCV and pyopencl loaded has
    ~400 mappings: 9 ms of every worker's start-up by a scan).
    """
    starts, ends = ranges
    i = bisect.bisect_right(starts, address) - 1
    return i >= 0 and address + size <= ends[i]


def _c_string(ranges, address: int, limit: int = 32):
    if address == 0 or not _is_readable(ranges, address, limit):
        return None
    return ctypes.string_at(address, limit).split(b"\0", 1)[0]


def _cpu_name_slot(ranges, record: int):
    """Address of the record's CPU-name pointer, or None where the layout is not recognised."""
    for offset in range(0, RECORD_SCAN_BYTES - POINTER_BYTES, POINTER_BYTES):
        slot = record + offset
        if not _is_readable(ranges, slot, 2 * POINTER_BYTES):
            return None
        triple = _c_string(ranges, ctypes.c_uint64.from_address(slot).value)
        if triple is None or not triple.startswith(b"x86_64-"):
            continue
        name_slot = slot + POINTER_BYTES
        if _c_string(ranges, ctypes.c_uint64.from_address(name_slot).value) == UNRECOGNISED_CPU:
            return name_slot
    return None


def needs_retarget(device) -> bool:
    """Whether ``device`` is a PoCL x86-64 CPU device whose LLVM cannot name the host CPU."""
    import pyopencl as cl
    return ("PoCL" in device.platform.version and bool(device.type & cl.device_type.CPU)
            and _platform.machine() in ("x86_64", "AMD64") and "LLVM 14" in device.platform.version)


def retarget_unknown_cpu(device):
    """Give PoCL a CPU name its compiler accepts when LLVM calls the host ``generic``.

    Parameters
    ----------
    device : pyopencl.Device
        Any device; only a PoCL CPU device on x86-64 with LLVM 14 is examined.

    Returns
    -------
    str or None
        The CPU name now in PoCL's record, or None where nothing was changed
        (another device, a CPU LLVM knows, an unrecognised record layout).
    """
    if not needs_retarget(device):
        return None
    with _lock:
        if device.int_ptr in _names:
            return _names[device.int_ptr].value.decode()
        try:
            slot = _cpu_name_slot(_readable_ranges(), device.int_ptr)
        except (OSError, ValueError):
            return None
        if slot is None:
            return None
        name = ctypes.create_string_buffer(cpu_name(_host_flags()).encode("ascii"))
        _names[device.int_ptr] = name
        ctypes.c_uint64.from_address(slot).value = ctypes.addressof(name)
        return name.value.decode()


def retargeted_cpu(device):
    """The CPU name :func:`retarget_unknown_cpu` gave ``device``'s compiler, or None."""
    name = _names.get(device.int_ptr)
    return None if name is None else name.value.decode()
