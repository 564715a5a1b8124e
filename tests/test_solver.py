"""Multigrid-PCG solver against the exact sparse solve of the same system."""
import numpy as np
import pytest

from pvgcl.errors import InputError
from pvgcl.solver import (MultigridSolver, SolveResult, build_system, reference_solve,
                          pin_islands, solve)
from pvgcl.solver.hierarchy import coarsen_dirichlet, level_shapes
from pvgcl.solver.synthetic import curve_system

#: The accuracy target: half an 8-bit step.
TARGET = 0.5 / 255


@pytest.fixture(scope="module")
def system512():
    mask, values, f = curve_system((512, 512), seed=3)
    return mask, values, f, reference_solve(mask, values, f)


@pytest.fixture(scope="module")
def solver512(system512):
    mask, values, _, _ = system512
    s = MultigridSolver(None, mask.shape)
    s.set_mask(mask, values)
    return s


def residual_of(mask, values, f, u):
    """Max |A u - b| of the free pixels, with the shared assembly."""
    A, b, idx = build_system(mask, values, f)
    return np.abs(A @ u[idx >= 0].astype(np.float64) - b).max()


def test_curve_system_is_curve_like():
    mask, values, f = curve_system((256, 256), seed=0)
    assert 0.02 < mask.mean() < 0.06
    assert np.all(f[mask] == 0)
    assert values.min() >= 0 and values.max() <= 1


def test_build_system_is_spd_and_reference_satisfies_it():
    mask, values, f = curve_system((64, 48), seed=1)
    A, b, idx = build_system(mask, values, f)
    n = int((~mask).sum())
    assert A.shape == (n, n) and b.shape == (n, 3)
    assert abs(A - A.T).max() == 0
    u = reference_solve(mask, values, f)
    np.testing.assert_allclose(A @ u[idx >= 0], b, atol=1e-9)
    assert np.array_equal(u[mask], values[mask].astype(np.float64))


def test_accuracy_512_curves(system512, solver512):
    mask, values, f, ref = system512
    res = solver512.solve(f)
    assert isinstance(res, SolveResult)
    assert res.converged
    assert res.u.shape == (512, 512, 3) and res.u.dtype == np.float32
    err = np.abs(res.u - ref).max()
    assert err <= TARGET, f"max error {err * 255:.3f}/255 after {res.iterations} iterations"
    assert np.array_equal(res.u[mask], values[mask])
    assert res.vcycles == res.iterations + 1
    assert 2 <= res.iterations <= 15


def test_tight_tolerance_reaches_float32_accuracy(system512, solver512):
    mask, values, f, ref = system512
    res = solver512.solve(f, tol=1e-6)
    assert res.converged
    assert np.abs(res.u - ref).max() < 1e-4


def test_max_iter_stops_unconverged(system512, solver512):
    _, _, f, _ = system512
    res = solver512.solve(f, tol=1e-9, max_iter=2)
    assert res.iterations == 2 and not res.converged


def test_warm_start_needs_fewer_iterations(system512, solver512):
    mask, values, f, _ = system512
    first = solver512.solve(f)
    # a colour edit: one side's colours shift a little
    edited = values.copy()
    edited[mask] = np.clip(edited[mask] * 0.97 + 0.01, 0, 1)
    solver512.set_mask(mask, edited)
    cold = solver512.solve(f)
    warm = solver512.solve(f, x0=first.u)
    ref = reference_solve(mask, edited, f)
    assert np.abs(warm.u - ref).max() <= TARGET
    assert warm.iterations < cold.iterations
    solver512.set_mask(mask, values)


def test_warm_start_in_place_on_device(system512, solver512):
    mask, values, f, ref = system512
    state = solver512.new_state()
    cold = solver512.solve(f, out=state)
    again = solver512.solve(f, x0=state, out=state)
    assert again.iterations <= 1
    assert np.abs(again.u - ref).max() <= TARGET
    assert cold.state is state


def solved_state_and_local_edit(system, solver, rows, cols, amount):
    """A device state solving ``system``, and its f with ``amount`` added on a box."""
    mask, values, f, _ = system
    state = solver.new_state()
    solver.solve(f, out=state)
    f2 = f.copy()
    f2[rows, cols] += amount
    f2[mask] = 0
    return state, f2


def test_warm_start_without_merge_after_an_f_edit(system512, solver512):
    """A state solved with the current Dirichlet values needs no merge: after
    an edit of f the in-place warm start with merge=False still converges to
    the exact solve of the new f."""
    mask, values, _, _ = system512
    state, f2 = solved_state_and_local_edit(system512, solver512, slice(200, 260),
                                            slice(100, 180), 5e-3)
    res = solver512.solve(f2, x0=state, out=state, merge=False)
    assert np.abs(res.u - reference_solve(mask, values, f2)).max() <= TARGET


@pytest.mark.parametrize("initial", ["zero", "pullpush"])
def test_other_cold_guesses_also_converge(system512, solver512, initial):
    mask, values, f, ref = system512
    res = solver512.solve(f, initial=initial)
    assert np.abs(res.u - ref).max() <= TARGET


def test_neumann_ramp_exact():
    """Left column 0, right column 1, f = 0: the exact answer is x / (W - 1) on every row."""
    H, W = 37, 100
    mask = np.zeros((H, W), bool)
    mask[:, 0] = mask[:, -1] = True
    values = np.zeros((H, W, 3), np.float32)
    values[:, -1] = [1.0, 0.5, 0.25]
    f = np.zeros((H, W, 3), np.float32)
    u = solve(mask, values, f)
    ramp = np.arange(W) / (W - 1)
    expected = ramp[None, :, None] * np.array([1.0, 0.5, 0.25])[None, None, :]
    assert np.abs(u - expected).max() <= TARGET


def test_neumann_quadratic_1d_like():
    """u(0) = 0, f = c, Neumann elsewhere: compare with the direct solve (a parabola)."""
    H, W = 20, 64
    mask = np.zeros((H, W), bool)
    mask[:, 0] = True
    values = np.zeros((H, W, 3), np.float32)
    f = np.full((H, W, 3), 1e-4, np.float32)
    f[mask] = 0
    u = solve(mask, values, f)
    ref = reference_solve(mask, values, f)
    assert np.abs(u - ref).max() <= TARGET
    # constant along the Neumann direction
    assert np.abs(u - u[:1]).max() < 1e-4


def test_enclosed_region_inside_closed_curve():
    H = W = 96
    yy, xx = np.mgrid[:H, :W]
    ring = np.abs(np.hypot(yy - 48, xx - 48) - 30) < 0.8
    mask = ring
    values = np.zeros((H, W, 3), np.float32)
    values[ring] = [0.9, 0.2, 0.4]
    f = np.zeros((H, W, 3), np.float32)
    f[~mask] = 1e-4
    u = solve(mask, values, f)
    ref = reference_solve(mask, values, f)
    assert np.abs(u - ref).max() <= TARGET


def test_pure_neumann_island_is_pinned():
    """No Dirichlet pixel: pixel (0, 0) is pinned to 0 (documented rule)."""
    H, W = 40, 33
    rng = np.random.default_rng(0)
    f = rng.standard_normal((H, W, 3)).astype(np.float32) * 1e-3
    f -= f.mean(axis=(0, 1))            # compatible: sum f = 0
    mask = np.zeros((H, W), bool)
    values = np.zeros((H, W, 3), np.float32)
    pm, pv, pinned = pin_islands(mask, values)
    assert pinned and pm.sum() == 1 and pm[0, 0]
    u = solve(mask, values, f, tol=1e-6)
    ref = reference_solve(mask, values, f)
    assert np.all(u[0, 0] == 0)
    assert np.abs(u - ref).max() <= TARGET
    # every equation holds, also the pinned pixel's, since f is compatible
    lap = np.zeros_like(ref)
    for ax, sh in ((0, 1), (0, -1), (1, 1), (1, -1)):
        nb = np.roll(ref, sh, axis=ax)
        inside = np.ones((H, W), bool)
        if ax == 0:
            inside[0 if sh == 1 else -1, :] = False
        else:
            inside[:, 0 if sh == 1 else -1] = False
        lap += np.where(inside[..., None], nb - ref, 0)
    assert np.abs(lap - f).max() < 1e-6


@pytest.mark.parametrize("shape", [(16, 16), (17, 31), (31, 17), (1, 40), (40, 1), (2, 2),
                                   (3, 5), (130, 67)])
def test_small_and_odd_sizes(shape):
    H, W = shape
    rng = np.random.default_rng(H * 1000 + W)
    mask = rng.random((H, W)) < 0.08
    mask[H // 2, W // 2] = True
    values = rng.random((H, W, 3)).astype(np.float32)
    f = (rng.standard_normal((H, W, 3)) * 1e-3).astype(np.float32)
    f[mask] = 0
    u = solve(mask, values, f)
    ref = reference_solve(mask, values, f)
    assert u.shape == (H, W, 3)
    assert np.abs(u - ref).max() <= TARGET


def test_one_pixel_and_all_dirichlet():
    values = np.full((1, 1, 3), 0.3, np.float32)
    assert np.allclose(solve(np.ones((1, 1), bool), values, np.zeros((1, 1, 3))), 0.3)
    assert np.allclose(solve(np.zeros((1, 1), bool), values, np.zeros((1, 1, 3))), 0.0)
    mask = np.ones((5, 7), bool)
    vals = np.random.default_rng(1).random((5, 7, 3)).astype(np.float32)
    assert np.array_equal(solve(mask, vals, np.zeros((5, 7, 3))), vals)


def test_channels_are_independent():
    mask, values, f = curve_system((96, 128), seed=5)
    u = solve(mask, values, f)
    perm = [2, 0, 1]
    up = solve(mask, values[..., perm], f[..., perm])
    np.testing.assert_array_equal(up, u[..., perm])
    # a channel with zero data stays exactly zero whatever the others do
    v0, f0 = values.copy(), f.copy()
    v0[..., 1] = 0
    f0[..., 1] = 0
    assert np.all(solve(mask, v0, f0)[..., 1] == 0)


def test_coarsening_rules():
    d = np.zeros((5, 7), bool)
    d[4, 6] = True
    c = coarsen_dirichlet(d)
    assert c.shape == (3, 4) and c[2, 3] and c.sum() == 1
    assert level_shapes((1024, 1024))[-1] == (16, 16)
    assert len(level_shapes((8, 8))) == 2
    assert level_shapes((1, 40)) == [(1, 40), (1, 20), (1, 10)]


def test_input_errors():
    s = MultigridSolver(None, (8, 8))
    with pytest.raises(InputError):
        s.solve(np.zeros((8, 8, 3), np.float32))          # no mask yet
    with pytest.raises(InputError):
        s.set_mask(np.zeros((8, 9), bool), np.zeros((8, 9, 3)))
    s.set_mask(np.eye(8, dtype=bool), np.zeros((8, 8, 3)))
    with pytest.raises(InputError):
        s.solve(np.zeros((8, 8), np.float32))
    with pytest.raises(InputError):
        s.solve(np.full((8, 8, 3), np.nan, np.float32))
    with pytest.raises(InputError):
        MultigridSolver(None, (0, 4))
    with pytest.raises(InputError, match=r"values must have shape \(8, 8, 3\) or \(8, 3\)"):
        s.set_values(np.zeros((7, 3), np.float32))
    with pytest.raises(InputError, match="values contains NaN"):
        s.set_values(np.full((8, 3), np.inf, np.float32))
    off_mask_nan = np.zeros((8, 8, 3), np.float32)
    off_mask_nan[0, 5] = np.nan                                # an image is checked whole
    with pytest.raises(InputError, match="values contains NaN"):
        s.set_values(off_mask_nan)


def test_bad_values_leave_the_mask_as_it_was():
    mask, values, f = curve_system((40, 48), seed=2)
    s = MultigridSolver(None, mask.shape)
    s.set_mask(mask, values)
    with pytest.raises(InputError, match=r"values must have shape \(40, 48, 3\)"):
        s.set_mask(np.zeros(mask.shape, bool), values[mask][:-1])
    assert np.abs(s.solve(f).u - reference_solve(mask, values, f)).max() <= TARGET


def test_values_of_the_mask_pixels_alone_are_the_same_problem():
    """set_mask / set_values take an image of values or those of the mask
    pixels in row-major order; both give the same solution."""
    mask, values, f = curve_system((90, 70), seed=8)
    a = MultigridSolver(None, mask.shape)
    a.set_mask(mask, values)
    b = MultigridSolver(None, mask.shape)
    b.set_mask(mask, values[mask])
    np.testing.assert_array_equal(a.solve(f).u, b.solve(f).u)
    brighter = np.clip(values + 0.1, 0, 1)
    b.set_values(brighter[mask])
    a.set_values(brighter)
    np.testing.assert_array_equal(a.solve(f).u, b.solve(f).u)
    assert np.abs(b.solve(f).u - reference_solve(mask, brighter, f)).max() <= TARGET


def test_device_level_setup_matches_host_rules():
    from pvgcl.solver.hierarchy import free_over_degree
    mask, values, _ = curve_system((75, 130), seed=2)
    s = MultigridSolver(None, mask.shape)
    s.set_mask(mask, values)
    d = mask
    for lv in s.levels:
        assert np.array_equal(lv.dm.get().reshape(lv.H, lv.W).astype(bool), d)
        np.testing.assert_array_equal(lv.sd.get(), free_over_degree(d, lv))
        d = coarsen_dirichlet(d)


@pytest.mark.parametrize("vw, inline", [(4, True), (8, True), (4, False), (16, False)])
def test_other_vector_widths(vw, inline):
    """The GPU default (4, built-in vector operations) and other widths give
    the same answers as the CPU default (16, inlined vector operations)."""
    mask, values, f = curve_system((70, 101), seed=6)
    s = MultigridSolver(None, mask.shape, vector_width=vw, inline_vector_ops=inline)
    s.set_mask(mask, values)
    res = s.solve(f)
    assert np.abs(res.u - reference_solve(mask, values, f)).max() <= TARGET


def test_warm_correction_after_an_f_edit(system512, solver512):
    mask, values, f, _ = system512
    first = solver512.solve(f).u
    yy, xx = np.mgrid[:512, :512]
    bump = (np.exp(-((yy - 200) ** 2 + (xx - 300) ** 2) / (2 * 40.0 ** 2)) * 2e-3).astype(np.float32)
    f2 = f + bump[..., None] * np.array([1.0, -0.5, 0.2], np.float32)
    f2[mask] = 0
    ref = reference_solve(mask, values, f2)
    plain = solver512.solve(f2, x0=first, warm_correction=False)
    corrected = solver512.solve(f2, x0=first)
    assert corrected.coarse_iterations > 0 and plain.coarse_iterations == 0
    assert corrected.iterations <= plain.iterations
    for res in (plain, corrected):
        assert np.abs(res.u - ref).max() <= TARGET


def test_two_stage_reduction_matches_one_stage(system512, solver512):
    """The first reduction stage (mg_reduce_partials) changes only the summation order."""
    mask, values, f, ref = system512
    two = solver512.solve(f)
    items = solver512.red_items
    solver512.red_items = 10 ** 9            # skip the first stage
    try:
        one = solver512.solve(f)
    finally:
        solver512.red_items = items
    assert two.iterations == one.iterations
    assert np.abs(two.u - one.u).max() <= 1e-4      # float32 summation order, through CG
    assert np.abs(two.u - ref).max() <= TARGET


def test_warm_correction_runs_its_fixed_iterations(system512, solver512):
    from pvgcl.solver.strategies import WARM_CORRECTION_ITERATIONS
    mask, values, f, ref = system512
    state = solver512.new_state()
    solver512.solve(f * 0.5, out=state)
    res = solver512.solve(f, x0=state, out=state, warm_correction=True)
    assert res.coarse_iterations == WARM_CORRECTION_ITERATIONS
    assert res.converged and np.abs(res.u - ref).max() <= TARGET


def test_window_solve_after_a_local_change_of_f(system512, solver512):
    """changed=box: a window around the box is solved first, then the whole
    grid; the result is the exact solve of the new f all the same."""
    from pvgcl.solver.strategies import window_box
    mask, values, _, _ = system512
    state, f2 = solved_state_and_local_edit(system512, solver512, slice(300, 360),
                                            slice(200, 300), 4e-3)
    res = solver512.solve(f2, x0=state, out=state, merge=False, changed=(300, 360, 200, 300))
    y0, y1, x0, x1 = res.window
    assert y0 <= 300 - 64 and y1 >= 360 + 64 and x0 <= 200 - 64 and x1 >= 300 + 64
    assert res.window_iterations > 0
    assert np.abs(res.u - reference_solve(mask, values, f2)).max() <= TARGET
    # nothing changed or no box: no window
    assert solver512.solve(f2, x0=state, out=state, changed=None).window is None
    assert window_box((0, 0, 5, 5), solver512.shape) is None
    assert window_box((0, 512, 0, 512), solver512.shape) is None        # would cover the image


def test_reshape_reuses_the_buffers_for_a_smaller_grid():
    big = MultigridSolver(None, (256, 192))
    for shape in ((150, 97), (256, 64), (71, 190)):
        mask, values, f = curve_system(shape, seed=sum(shape))
        big.reshape(shape)
        big.set_mask(mask, values)
        res = big.solve(f)
        assert res.u.shape == shape + (3,)
        assert np.abs(res.u - reference_solve(mask, values, f)).max() <= TARGET
    with pytest.raises(InputError, match=r"shape \(300, 10\) exceeds the solver's capacity \(256, 192\)"):
        big.reshape((300, 10))


def test_kernel_signatures_match_the_kernel_source():
    """The host's one declaration of the kernels' argument lists
    (pvgcl.solver.contract) names every kernel of multigrid.cl and every
    argument in the source's order."""
    import re
    from pathlib import Path

    from pvgcl.solver.contract import SIGNATURES
    source = (Path(__file__).resolve().parents[1] / "kernels" / "multigrid.cl").read_text()
    found = {}
    for name, params in re.findall(r"__kernel void (\w+)\((.*?)\)\s*\{", source, re.S):
        found[name] = tuple(re.split(r"[\s*]+", p.strip())[-1] for p in params.split(","))
    assert set(found) == set(SIGNATURES)
    for name, args in found.items():
        assert SIGNATURES[name].names == args, name


def test_bind_by_name_rejects_missing_and_unknown_arguments():
    from pvgcl.solver.contract import SIGNATURES
    with pytest.raises(TypeError, match=r"mg_setup_sd: missing arguments \['P'\], unknown \['Q'\]"):
        SIGNATURES["mg_setup_sd"].bind({"dm": None, "sd": None, "W": 1, "H": 1, "Q": 1})


def test_observed_launches_are_the_kernels_by_name():
    """observe_launches: every launch reported with its name, its arguments
    in the declared order and its event; None stops the reports."""
    import pyopencl as cl

    from pvgcl.solver.contract import SIGNATURES
    mask, values, f = curve_system((64, 80), seed=4)
    s = MultigridSolver(None, mask.shape)
    s.set_mask(mask, values)
    log = []
    s.observe_launches(lambda name, args, event: log.append((name, list(args), event)))
    res = s.solve(f)
    s.observe_launches(None)
    s.solve(f)
    names = [name for name, _, _ in log]
    assert set(names) <= set(SIGNATURES) and {"mg_cg_beta", "mg_tail", "mg_unpack"} <= set(names)
    assert names.count("mg_cg_alpha") >= res.iterations
    assert all(isinstance(e, cl.Event) for _, _, e in log)
    _, args, _ = [entry for entry in log if entry[0] == "mg_unpack"][-1]
    assert args[0].int_ptr == s.x.data.int_ptr and len(args) == len(SIGNATURES["mg_unpack"].args)
    assert len(log) == len(names)                   # nothing after observe_launches(None)
    assert np.abs(res.u - reference_solve(mask, values, f)).max() <= TARGET
