"""Rendering pipeline: one-off render and the incremental Renderer."""
import numpy as np
import pytest

from pvgcl.rasterize import rasterize
from pvgcl.renderer import Renderer, render
from pvgcl.solver import reference_solve
from pvgcl.solver.synthetic import add_random_region, synthetic_pvg

TARGET = 0.5 / 255


def exact(pvg, levels=None, scale=1.0):
    s = rasterize(pvg, levels, scale)
    return np.clip(reference_solve(s.mask, s.values, s.laplacian), 0, 1)


@pytest.fixture()
def pvg():
    return synthetic_pvg(192, 160, seed=4)


def test_render_512_matches_exact_solve():
    pvg = synthetic_pvg(512, 512, seed=1, n_regions=8)
    assert len(pvg.regions) == 8 and "residual" in pvg.fields
    img = render(pvg)
    assert img.shape == (512, 512, 3) and img.dtype == np.float32
    assert img.min() >= 0 and img.max() <= 1
    assert np.abs(img - exact(pvg)).max() <= TARGET


def test_renderer_incremental_uploads_and_warm_start(pvg):
    r = Renderer(pvg)
    r.render()
    cold = r.last_stats
    assert not cold["warm"] and set(cold["uploaded"]) == {"mask", "values", "f"}
    assert cold["converged"] and cold["iterations"] > 0
    assert set(cold["times"]) >= {"base", "top", "middle", "upload", "solve", "total"}

    # nothing changed: the previous image, no work
    r.render()
    assert r.last_stats["cached"] and r.last_stats["uploaded"] == []

    # middle edit: only f is rebuilt (from the cached top) and uploaded
    add_random_region(pvg, np.random.default_rng(0))
    img = r.render()
    st = r.last_stats
    assert st["uploaded"] == ["f"] and st["rasterized"] == ["middle"]
    assert st["warm"] and st["iterations"] < cold["iterations"]
    assert np.abs(img - exact(pvg)).max() <= TARGET

    # base edit (colours): mask and values, f stays on the device
    c = pvg.curves[0]
    c.set_colors(left=np.clip(c.left * 0.9 + 0.05, 0, 1))
    img = r.render()
    st = r.last_stats
    assert st["uploaded"] == ["mask", "values"] and st["rasterized"] == ["base"]
    assert st["warm"]
    assert np.abs(img - exact(pvg)).max() <= TARGET

    # top edit: the top Laplacian is recomputed, then the middle on top of it
    pvg.set_field("residual", pvg.fields["residual"].laplacian * 0.5)
    img = r.render()
    assert r.last_stats["rasterized"] == ["top", "middle"]
    assert np.abs(img - exact(pvg)).max() <= TARGET


def test_levels_and_scale(pvg):
    r = Renderer(pvg)
    base_only = r.render(levels="base")
    assert np.abs(base_only - exact(pvg, "base")).max() <= TARGET
    full = r.render()
    assert np.abs(full - base_only).max() > 1e-3          # regions and field matter
    half = r.render(scale=0.5)
    assert half.shape == (80, 96, 3)
    assert np.abs(half - exact(pvg, None, 0.5)).max() <= TARGET
    # back to the first levels: its own warm state, nothing re-uploaded
    again = r.render(levels="base")
    assert r.last_stats["cached"]
    np.testing.assert_array_equal(again, base_only)


def test_render_without_curves_is_finite():
    from pvgcl.model import HierarchicalPVG
    pvg = HierarchicalPVG(40, 30)
    img = render(pvg)
    assert img.shape == (30, 40, 3) and np.all(np.isfinite(img))
    assert np.all(img == 0)


def test_field_offsets_follow_the_levels(pvg):
    rng = np.random.default_rng(7)
    offsets = rng.normal(0, 0.05, (160, 192, 3)).astype(np.float32)
    pvg.set_field("residual", pvg.fields["residual"].laplacian, boundary=offsets)
    r = Renderer(pvg)
    full = r.render()
    assert np.abs(full - exact(pvg)).max() <= TARGET
    base = r.render(levels="base")  # no offsets: only the values are re-uploaded
    assert sorted(r.last_stats["uploaded"]) == ["f", "values"]
    assert np.abs(base - exact(pvg, "base")).max() <= TARGET
    again = r.render()  # the solver gets the offset values back; the image is the cached one
    assert r.last_stats["uploaded"] == ["values"] and r.last_stats["cached"]
    np.testing.assert_array_equal(again, full)
    pvg.fields["residual"].coefficient = 0.5  # top edit: new offsets and f
    half = r.render()
    assert set(r.last_stats["uploaded"]) == {"values", "f"} and r.last_stats["warm"]
    assert np.abs(half - exact(pvg)).max() <= TARGET


def test_region_edits_with_cached_patterns_match_a_fresh_render(pvg):
    r = Renderer(pvg)
    r.render()
    region = add_random_region(pvg, np.random.default_rng(3))
    r.render()
    pvg.regions[0].scale_laplacian(2.0)
    region.translate(4.0, 1.0)
    warm = r.render()
    assert r.last_stats["warm"] and r.last_stats["rasterized"] == ["middle"]
    assert np.abs(warm - exact(pvg)).max() <= TARGET
    assert np.abs(warm - render(pvg)).max() <= TARGET


def test_pooled_solver_keeps_nothing_of_its_last_user():
    """A renderer of a size seen before takes the previous one's solver from
    the pool; its render of another PVG is still the exact solve of that PVG."""
    from pvgcl.solver.pool import default_pool
    default_pool.clear()
    first, second = synthetic_pvg(160, 128, seed=5), synthetic_pvg(160, 128, seed=6)
    r = Renderer(first)
    r.render()
    solver = r._grids[1.0].solver
    r.close()
    assert len(default_pool) == 1 and not r._grids
    r2 = Renderer(second)
    img = r2.render()
    assert r2._grids[1.0].solver is solver and len(default_pool) == 0
    assert np.abs(img - exact(second)).max() <= TARGET
    # a closed renderer renders again, taking a solver back
    del r2
    again = r.render(levels="base")
    assert np.abs(again - exact(first, "base")).max() <= TARGET


def test_solver_pool_is_bounded_and_keyed_by_shape(ctx):
    from pvgcl.solver import MultigridSolver
    from pvgcl.solver.pool import SolverPool
    pool = SolverPool(max_idle=2)
    a, b, c = (MultigridSolver(ctx, (20, 30)) for _ in range(3))
    for s in (a, b, c):
        pool.give(s)
    assert len(pool) == 2                      # the oldest (a) was dropped
    assert pool.take(ctx, (20, 30)) is c       # the most recently returned first
    assert pool.take(ctx, (30, 20)) is not b   # another shape: a new solver
    assert pool.take(ctx, (20, 30)) is b and len(pool) == 0


def test_region_edit_solves_a_window_first_and_stays_exact():
    pvg = synthetic_pvg(512, 448, seed=9, n_regions=4)
    r = Renderer(pvg)
    r.render()
    rng = np.random.default_rng(3)
    region = add_random_region(pvg, rng)
    img = r.render()
    st = r.last_stats
    assert st["window"] is not None and st["window_iterations"] > 0 and st["uploaded"] == ["f"]
    assert np.abs(img - exact(pvg)).max() <= TARGET
    region.opacity = 0.3                                   # a light edit of the same region
    img = r.render()
    assert r.last_stats["window"] is not None
    assert np.abs(img - exact(pvg)).max() <= TARGET
    pvg.fields["residual"].coefficient = 0.5               # a global change: no window
    img = r.render()
    assert r.last_stats["window"] is None
    assert np.abs(img - exact(pvg)).max() <= TARGET
