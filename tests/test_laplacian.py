import numpy as np
import pytest
import scipy.sparse as sp

from pvgcl.laplacian import laplacian, laplacian_numpy


def neumann_matrix(h, w):
    """Independent assembly: graph Laplacian of the 4-neighbour grid, negated."""
    def path(n):
        return sp.diags([np.ones(n - 1), np.ones(n - 1)], [-1, 1])
    adjacency = sp.kron(sp.eye(h), path(w)) + sp.kron(path(h), sp.eye(w))
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    return (adjacency - sp.diags(degree)).tocsr()


def test_matches_sparse_operator_on_host_and_device(ctx):
    rng = np.random.default_rng(0)
    u = rng.random((23, 31, 3))
    A = neumann_matrix(23, 31)
    expect = np.stack([(A @ u[..., c].ravel()).reshape(23, 31) for c in range(3)], axis=-1)
    assert np.allclose(laplacian_numpy(u), expect, atol=1e-12)
    assert np.allclose(laplacian(u.astype(np.float32), ctx), expect, atol=2e-6)
    assert laplacian(u[..., 0].astype(np.float32), ctx).shape == (23, 31)


def test_sums_to_zero_and_kills_constants():
    u = np.random.default_rng(1).random((16, 17))
    assert abs(laplacian_numpy(u).sum()) < 1e-10
    assert not laplacian_numpy(np.full((5, 6, 3), 0.3)).any()


@pytest.mark.parametrize("shape", [(37, 53), (16, 17, 3), (20, 31, 4)])
def test_host_laplacian_matches_the_reference(shape):
    from pvgcl.laplacian import laplacian_host
    u = np.random.default_rng(1).random(shape)
    A = neumann_matrix(*shape[:2])  # the independent assembly above
    flat = u.reshape(shape[0] * shape[1], -1)
    expect = (A @ flat).reshape(shape)
    assert np.abs(laplacian_host(u) - expect).max() <= 1e-12  # float64 in, float64 out
    u32 = u.astype(np.float32)
    assert laplacian_host(u32).dtype == np.float32
    assert np.abs(laplacian_host(u32) - expect).max() <= 1e-5
