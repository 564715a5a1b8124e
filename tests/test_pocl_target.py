"""The PoCL CPU-name repair for hosts LLVM 14 does not know (pvgcl.pocl_target)."""
import ctypes

import pytest

from pvgcl import pocl_target


@pytest.mark.parametrize("flags, name", [
    ({"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx2", "fma", "bmi1", "bmi2",
      "f16c", "movbe", "avx", "sse4_2", "popcnt"}, "skylake-avx512"),
    ({"avx512f", "avx2", "fma", "bmi1", "bmi2", "f16c", "movbe", "avx", "sse4_2", "popcnt"},
     "haswell"),
    ({"avx", "sse4_2", "popcnt"}, "sandybridge"),
    ({"sse2"}, "x86-64"),
    (set(), "x86-64"),
])
def test_cpu_name_is_the_best_llvm14_cpu_the_flags_allow(flags, name):
    assert pocl_target.cpu_name(flags) == name


def _record(*strings):
    """A fake device record: a pad pointer, then pointers to ``strings``."""
    buffers = [ctypes.create_string_buffer(s) for s in strings]
    record = (ctypes.c_uint64 * (len(buffers) + 3))(
        0, 0, *(ctypes.addressof(b) for b in buffers), 0)
    return record, buffers


def test_the_cpu_name_slot_is_the_pointer_after_the_x86_triple():
    record, keep = _record(b"x86_64-unknown-linux-gnu", b"generic")
    ranges = pocl_target._readable_ranges()
    slot = pocl_target._cpu_name_slot(ranges, ctypes.addressof(record))
    assert slot == ctypes.addressof(record) + 3 * pocl_target.POINTER_BYTES
    assert keep


@pytest.mark.parametrize("strings", [
    (b"x86_64-unknown-linux-gnu", b"znver3"),      # a CPU LLVM knows: nothing to repair
    (b"aarch64-unknown-linux-gnu", b"generic"),    # not x86
    (b"generic", b"x86_64-unknown-linux-gnu"),     # not the layout
])
def test_records_that_do_not_match_exactly_are_left_alone(strings):
    record, keep = _record(*strings)
    ranges = pocl_target._readable_ranges()
    assert pocl_target._cpu_name_slot(ranges, ctypes.addressof(record)) is None
    assert keep


def test_readable_is_inside_one_mapping():
    """The bisection agrees with its definition (some one mapping holds all
    the bytes), adjacent mappings and the edges of each included."""
    import random
    spans = [(100, 200), (200, 260), (300, 301), (1000, 5000)]      # two adjacent
    ranges = ([lo for lo, _ in spans], [hi for _, hi in spans])
    rng = random.Random(0)
    for _ in range(3000):
        address, size = rng.randrange(0, 5200), rng.randrange(1, 80)
        expected = any(lo <= address and address + size <= hi for lo, hi in spans)
        assert pocl_target._is_readable(ranges, address, size) == expected
    assert pocl_target._is_readable(ranges, 100, 100) and not pocl_target._is_readable(ranges, 150, 100)
