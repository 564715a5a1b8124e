"""The OpenCL median filter: both kernels exact against scipy, and the
generated sorting networks of ``kernels/median.cl`` up to date and correct.

This module also holds the generator of those networks (:func:`network_source`):
after changing it, paste its output between the BEGIN/END markers of the
kernel file (``test_generated_block_is_current`` says when they differ).
"""
import itertools
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest
from scipy import ndimage

from pvgcl.filters import MAX_NETWORK_RADIUS as HOST_MAX_NETWORK_RADIUS
from pvgcl.filters import median_filter

KERNEL_FILE = Path(__file__).resolve().parents[1] / "kernels" / "median.cl"
#: Work-group shape used to launch the kernels directly.
LOCAL = (16, 4, 1)
#: Inputs up to this many wires have their sorting networks checked on every
#: 0/1 input (the 0-1 principle: that proves them for all inputs).
ZERO_ONE_LIMIT = 14
#: Random inputs checked per network above that size.
RANDOM_TRIALS = 300


# -- generator -------------------------------------------------------------------
BEGIN = "// BEGIN GENERATED NETWORKS"
END = "// END GENERATED NETWORKS"
MAX_NETWORK_RADIUS = 5


def merge_exchange(n):
    """Batcher's merge-exchange sorting network for n inputs (Knuth, TAOCP
    vol. 3, 5.2.2, Algorithm M), as ordered (i, j) pairs, i < j."""
    pairs = []
    if n < 2:
        return pairs
    t = (n - 1).bit_length()
    p = 1 << (t - 1)
    while p > 0:
        q, r, d = 1 << (t - 1), 0, p
        while True:
            pairs.extend((i, i + d) for i in range(n - d) if i & p == r)
            if q == p:
                break
            d, q, r = q - p, q >> 1, p
        p >>= 1
    return pairs


def prune(pairs, outputs):
    """The compare-exchanges that can affect the wires in ``outputs``."""
    needed, kept = set(outputs), []
    for i, j in reversed(pairs):
        if i in needed or j in needed:
            kept.append((i, j))
            needed |= {i, j}
    return kept[::-1]


def candidates(radius):
    """(row, column) cells of the column- and row-sorted window that can hold the median."""
    k = 2 * radius + 1
    middle = (k * k) // 2
    return [(i, j) for i in range(k) for j in range(k)
            if (i + 1) * (j + 1) <= middle + 1 and (k - i) * (k - j) <= middle + 1]


def _lines(ops, per_line=6):
    return [" ".join(ops[n:n + per_line]) + " \\" for n in range(0, len(ops), per_line)]


def network_source():
    """The generated block of kernels/median.cl (between BEGIN and END)."""
    out = [BEGIN, "// Written by tests/test_filters.py (network_source); do not edit by hand."]
    for radius in range(1, MAX_NETWORK_RADIUS + 1):
        k = 2 * radius + 1
        cells = candidates(radius)
        rows = {}
        for i, j in cells:
            rows.setdefault(i, []).append(j)
        column = merge_exchange(k)
        out.append(f"#{'if' if radius == 1 else 'elif'} RADIUS == {radius}")
        out.append(f"#define CANDIDATES {len(cells)}")
        out.append("#define SORT_COLUMN(j) \\")
        out += _lines([f"CE(v[{a}][j], v[{b}][j])" for a, b in column])
        out.append("")
        out.append("#define SORT_ROWS \\")
        ops = [f"CE(v[{i}][{a}], v[{i}][{b}])" for i in sorted(rows)
               for a, b in prune(merge_exchange(k), rows[i])]
        out += _lines(ops)
        out.append("")
        out.append("#define GATHER \\")
        out += _lines([f"cand[{n}] = v[{i}][{j}];" for n, (i, j) in enumerate(cells)])
        out.append("")
        out.append("#define SELECT \\")
        out += _lines([f"CE(cand[{a}], cand[{b}])" for a, b in
                       prune(merge_exchange(len(cells)), [len(cells) // 2])])
        out.append("")
    out.append("#endif")
    out.append(END)
    return "\n".join(out)


# -- the networks --------------------------------------------------------------------
def _apply(pairs, values):
    values = np.array(values, dtype=np.float64)       # (..., n) batch
    for i, j in pairs:
        lo = np.minimum(values[..., i], values[..., j])
        values[..., j] = np.maximum(values[..., i], values[..., j])
        values[..., i] = lo
    return values


def test_generated_block_is_current():
    text = KERNEL_FILE.read_text()
    block = text[text.index(BEGIN):text.index(END) + len(END)]
    assert block == network_source(), "regenerate the block with tests/test_filters.py"
    assert f"#define MAX_NETWORK_RADIUS {MAX_NETWORK_RADIUS}" in text
    assert HOST_MAX_NETWORK_RADIUS == MAX_NETWORK_RADIUS


@pytest.mark.parametrize("n", range(1, 74))
def test_merge_exchange_sorts(n):
    pairs = merge_exchange(n)
    assert all(0 <= i < j < n for i, j in pairs)
    if n <= ZERO_ONE_LIMIT:
        inputs = np.array(list(itertools.product((0.0, 1.0), repeat=n)))
    else:
        inputs = np.random.default_rng(n).integers(0, 5, (RANDOM_TRIALS, n)).astype(float)
    np.testing.assert_array_equal(_apply(pairs, inputs), np.sort(inputs, axis=1))


@pytest.mark.parametrize("radius", range(1, MAX_NETWORK_RADIUS + 1))
def test_candidates_are_symmetric_and_select_the_median(radius):
    k = 2 * radius + 1
    cells = candidates(radius)
    assert set(cells) == {(k - 1 - i, k - 1 - j) for i, j in cells}
    # Whole pipeline in numpy: sorted columns, pruned row networks, pruned
    # selection on the candidates == the median, on windows with many ties.
    rng = np.random.default_rng(radius)
    windows = rng.integers(0, 6, (RANDOM_TRIALS, k, k)).astype(float)
    ordered = np.sort(np.sort(windows, axis=1), axis=2)
    picked = np.stack([ordered[:, i, j] for i, j in cells], axis=1)
    select = prune(merge_exchange(len(cells)), [len(cells) // 2])
    got = _apply(select, picked)[:, len(cells) // 2]
    np.testing.assert_array_equal(got, np.median(windows.reshape(RANDOM_TRIALS, -1), axis=1))


# -- the kernels ----------------------------------------------------------------------
def _run_kernel(ctx, name, image, radius):
    kernel = cl.Kernel(ctx.program("median", (f"-DRADIUS={radius}",)), name)
    height, width = image.shape[:2]
    channels = image.shape[2] if image.ndim == 3 else 1
    src = ctx.to_device(np.ascontiguousarray(image, dtype=np.float32))
    dst = ctx.empty(image.shape, np.float32)
    size = (-(-width // LOCAL[0]) * LOCAL[0], -(-height // LOCAL[1]) * LOCAL[1], channels)
    kernel(ctx.queue, size, LOCAL, src.data, dst.data,
           np.int32(width), np.int32(height), np.int32(channels))
    return dst.get()


def _image(shape, seed):
    rng = np.random.default_rng(seed)
    image = (rng.random(shape) * 4 - 2).astype(np.float32)
    image[: shape[0] // 2] = np.round(image[: shape[0] // 2] * 2) / 2    # many ties
    image.flat[::7] = -0.0
    return image


@pytest.mark.parametrize("shape", [(1, 1), (2, 7), (5, 3), (37, 53), (19, 23, 3)])
@pytest.mark.parametrize("radius", range(1, MAX_NETWORK_RADIUS + 1))
def test_both_kernels_match_scipy(ctx, shape, radius):
    image = _image(shape, radius + sum(shape))
    size = (2 * radius + 1,) * 2 + ((1,) if len(shape) == 3 else ())
    expected = ndimage.median_filter(image, size=size, mode="nearest")
    for name in ("median_filter", "median_filter_network"):
        got = _run_kernel(ctx, name, image, radius)
        np.testing.assert_array_equal(got, expected, err_msg=name)


@pytest.mark.parametrize("radius", [1, 3, 5, 6])
def test_public_function_matches_scipy(radius):
    image = _image((70, 45, 2), radius)
    expected = ndimage.median_filter(image, size=(2 * radius + 1,) * 2 + (1,), mode="nearest")
    np.testing.assert_array_equal(median_filter(image, radius), expected)
