"""The GPU code paths, run on the CPU device with GPU-like settings.

No GPU was available while these kernels were written; ``PVGCL_GPU_PATHS=1``
makes every device take the GPU branches (vector width 4 in the solver, 1 in
FLIP, the standard vector built-ins instead of ``-DINLINE_VECTOR_OPS``, the
generic median kernel) and ``PVGCL_MAX_WORK_GROUP`` forces small work-groups
(reductions, 2-D kernels, FLIP), as a GPU's per-kernel limits can.  The
results are checked against the same independent references as on the CPU
paths: the exact sparse solve and flip-evaluator.
"""
from __future__ import annotations

import numpy as np
import pytest

from pvgcl.benchmark import correctness
from pvgcl.device import GPU_PATHS_ENV, MAX_WORK_GROUP_ENV, DeviceError
from pvgcl.solver import MultigridSolver, reference_solve
from pvgcl.solver.pool import default_pool
from pvgcl.solver.synthetic import curve_system

#: A small work-group: a quarter of the smallest common GPU limit (64 on
#: some mobile GPUs), and fewer work-items than the 2-D kernels' default.
SMALL_GROUP = 16


@pytest.fixture()
def gpu_like(monkeypatch):
    monkeypatch.setenv(GPU_PATHS_ENV, "1")
    monkeypatch.setenv(MAX_WORK_GROUP_ENV, str(SMALL_GROUP))
    default_pool.clear()            # no solver built under the CPU settings
    yield
    default_pool.clear()            # nor one built here for later tests


def test_settings_reach_the_solver_and_flip(ctx, gpu_like):
    from pvgcl.metrics import FlipScorer
    assert ctx.gpu_code_paths and ctx.max_work_group_size == SMALL_GROUP
    solver = MultigridSolver(ctx, (90, 130))
    assert (solver.vw, solver.red_wg, solver.wg) == (4, SMALL_GROUP, SMALL_GROUP)
    assert all(np.prod(lv.launch()[1]) <= SMALL_GROUP for lv in solver.levels)
    scorer = FlipScorer((40, 50), device=ctx)
    assert (scorer.vector_width, scorer.local_size, scorer._reduce_size) == (1, SMALL_GROUP, SMALL_GROUP)
    multigrid = [o for n, o in ctx._programs if n == "multigrid" and f"-DRED_WG={SMALL_GROUP}" in o]
    flip = [o for n, o in ctx._programs if n == "flip" and f"-DLOCAL_X={SMALL_GROUP}" in o]
    assert multigrid and flip
    assert not any("-DINLINE_VECTOR_OPS" in o for o in multigrid + flip)


def test_render_gate_passes_on_gpu_paths(ctx, gpu_like):
    result = correctness.check_render(ctx)
    assert result["passed"], result


def test_flip_gate_passes_on_gpu_paths(ctx, gpu_like):
    result = correctness.check_flip(ctx)
    assert result["passed"], result


@pytest.mark.parametrize("shape", [(77, 203), (300, 260)])
def test_solver_on_gpu_paths_matches_the_exact_solve(ctx, gpu_like, shape):
    # 300×260: full levels above the one-work-group tail, odd coarse sizes
    mask, values, f = curve_system(shape, seed=4)
    solver = MultigridSolver(ctx, shape)
    solver.set_mask(mask, values)
    res = solver.solve(f)
    assert res.converged
    assert np.abs(res.u - reference_solve(mask, values, f)).max() <= 0.5 / 255


def test_median_filter_on_gpu_paths_is_exact(ctx, gpu_like):
    from scipy import ndimage
    from pvgcl.filters import median_filter
    image = np.random.default_rng(3).random((37, 51, 3)).astype(np.float32)
    expect = ndimage.median_filter(image, size=(5, 5, 1), mode="nearest")
    np.testing.assert_array_equal(median_filter(image, 2, ctx), expect)


@pytest.mark.parametrize("text", ["zero", "0", "-4"])
def test_bad_work_group_cap_is_refused(ctx, monkeypatch, text):
    monkeypatch.setenv(MAX_WORK_GROUP_ENV, text)
    with pytest.raises(DeviceError, match=f"^{MAX_WORK_GROUP_ENV} must be a positive integer"):
        ctx.max_work_group_size


def test_the_switch_changes_code_paths_not_the_device_type(ctx, monkeypatch):
    monkeypatch.delenv(GPU_PATHS_ENV, raising=False)
    monkeypatch.delenv(MAX_WORK_GROUP_ENV, raising=False)
    is_gpu = ctx.is_gpu
    assert ctx.gpu_code_paths == is_gpu
    assert ctx.max_work_group_size == ctx.device.max_work_group_size
    monkeypatch.setenv(GPU_PATHS_ENV, "1")
    assert ctx.gpu_code_paths and ctx.is_gpu == is_gpu
    monkeypatch.setenv(GPU_PATHS_ENV, "0")
    assert ctx.gpu_code_paths == is_gpu


def test_kernels_accepting_smaller_work_groups_get_them(ctx, gpu_like, monkeypatch):
    """A GPU kernel can accept fewer work-items per group than the device
    (``CL_KERNEL_WORK_GROUP_SIZE``, register use): the solver and FLIP
    rebuild with the size every kernel accepts, and stay exact."""
    from pvgcl.device import DeviceContext
    from pvgcl.metrics import FlipScorer
    monkeypatch.setenv(MAX_WORK_GROUP_ENV, "256")
    kernel_limit = 8
    monkeypatch.setattr(DeviceContext, "kernel_work_group_limit",
                        lambda self, kernels: min(self.max_work_group_size, kernel_limit))
    solver = MultigridSolver(ctx, (90, 130))
    assert (solver.red_wg, solver.wg) == (kernel_limit, kernel_limit)
    scorer = FlipScorer((40, 50), device=ctx)
    assert (scorer.local_size, scorer._reduce_size) == (kernel_limit, kernel_limit)
    assert correctness.check_render(ctx)["passed"]
    assert correctness.check_flip(ctx)["passed"]


def test_edge_kernels_on_gpu_paths_equal_the_cpu_paths(ctx, monkeypatch):
    # One pixel per work-item (GPU) and 16-wide rows with a partial last
    # group (CPU, 83 = 5·16 + 3 columns) sum the same terms in the same order.
    from scipy import ndimage
    from pvgcl.vectorization import dcmask, edges
    rng = np.random.default_rng(5)
    img = ndimage.gaussian_filter(rng.random((61, 83, 3)), (1.5, 1.5, 0)).astype(np.float32)
    img = (img - img.min()) / np.ptp(img)
    cpu = edges.probability_edges(img, ctx)
    cpu_drop = dcmask.rank_drop(cpu.strength, ctx=ctx)
    monkeypatch.setenv(GPU_PATHS_ENV, "1")
    monkeypatch.setenv(MAX_WORK_GROUP_ENV, str(SMALL_GROUP))
    gpu = edges.probability_edges(img, ctx)
    assert cpu.thin.any() and 0 < (cpu_drop > 0).mean() < 1
    for name in ("strength", "orientation", "nms", "thin"):
        np.testing.assert_array_equal(getattr(gpu, name), getattr(cpu, name))
    np.testing.assert_array_equal(dcmask.rank_drop(cpu.strength, ctx=ctx), cpu_drop)
