"""The AMG cycle of the Stokes preconditioner (voxperm.stokes.amg) and its precision choice."""
import numpy as np
import pytest
import scipy.sparse as sp

from voxperm.stokes.amg import VCycle
from voxperm.stokes.precond import precision_for


def _poisson(n):
    I = sp.identity(n)
    T = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    return (sp.kron(sp.kron(T, I), I) + sp.kron(sp.kron(I, T), I) + sp.kron(sp.kron(I, I), T)).tocsr()


def _contraction(V, A, b, k=6):
    x = np.zeros_like(b)
    r0 = np.linalg.norm(b)
    for _ in range(k):
        x = x + V(b - A @ x)
    return (np.linalg.norm(b - A @ x) / r0) ** (1.0 / k)


@pytest.mark.parametrize("method", ["rs", "sa"])
def test_cycle_converges_like_multigrid(method):
    # a V(1,1) cycle on the 3D Poisson matrix contracts the error by far more
    # than a smoother alone (Gauss-Seidel: ~0.99 per sweep at 20^3); 0.35 is a
    # loose bound for both hierarchies (measured 0.08-0.2)
    A = _poisson(20)
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    assert _contraction(VCycle(A, method=method, max_coarse=50), A, b) < 0.35


def test_two_cycles_are_one_cycle_applied_twice():
    A = _poisson(16)
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    V1 = VCycle(A, max_coarse=50)
    V2 = VCycle(A, max_coarse=50, cycles=2)
    x1 = V1(b)
    x1 = x1 + V1(b - A @ x1)
    np.testing.assert_allclose(V2(b), x1, rtol=1e-12, atol=1e-12)


def test_single_precision_cycle_matches_double_to_float32_roundoff():
    A = _poisson(16)
    b = np.random.default_rng(2).standard_normal(A.shape[0])
    xd = VCycle(A, max_coarse=50)(b)
    xs = VCycle(A, max_coarse=50, dtype=np.float32)(b)
    assert xs.dtype == np.float64  # handed back to the double-precision Krylov method
    # float32 carries ~6e-8 relative round-off; a cycle amplifies it a little
    assert np.linalg.norm(xs - xd) / np.linalg.norm(xd) < 1e-5


def test_precision_follows_rtol():
    # single precision stalls near 1e-7 (see precond.precision_for): finer
    # tolerances must get the double-precision cycle
    assert precision_for(1e-6) == "single"
    assert precision_for(1e-4) == "single"
    assert precision_for(1e-8) == "double"


def test_cycles_asked_at_call_time_and_buffers_do_not_leak_between_calls():
    # the work buffers are reused: a result handed back must not change when
    # the cycle runs again, and cycles=k at call time equals a k-cycle operator
    A = _poisson(16)
    rng = np.random.default_rng(3)
    b1, b2 = rng.standard_normal((2, A.shape[0]))
    V1 = VCycle(A, max_coarse=50, cycles=1)
    V2 = VCycle(A, max_coarse=50, cycles=2)
    x1 = V1(b1)
    keep = x1.copy()
    V1(b2)
    np.testing.assert_array_equal(x1, keep)
    np.testing.assert_allclose(V1(b1, cycles=2), V2(b1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(V2(b1, cycles=1), keep, rtol=1e-12, atol=1e-12)


def test_flexible_gmres_residual_is_the_true_one_with_a_rounding_preconditioner():
    # A preconditioner that rounds to float32 is not a linear operator: the
    # right-preconditioned update M^-1 (V y) then drifts from the Arnoldi
    # estimate.  Flexible GMRES (z_dtype) keeps K Z = V H in double precision,
    # so its estimate and the true residual agree to double round-off times
    # the Krylov dimension (1e-12 of ||b|| is a loose bound for 40 steps).
    from voxperm.stokes.krylov import gmres

    K = _poisson(12) + sp.diags(np.linspace(0, 3, 12**3))
    b = np.random.default_rng(4).standard_normal(K.shape[0])
    V = VCycle(K.tocsr(), max_coarse=50, dtype=np.float32)
    x, it, rel = gmres(lambda v: K @ v, V, b, rtol=1e-6, z_dtype=np.float32)
    true = np.linalg.norm(b - K @ x) / np.linalg.norm(b)
    assert rel <= 1e-6 and it < 40
    assert abs(true - rel) < 1e-12
