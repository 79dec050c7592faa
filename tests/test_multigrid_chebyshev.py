"""The multigrid's Chebyshev smoother (particledyn/solvers/multigrid.py, ``smoother="chebyshev"``):
its sweeps' factors make the Chebyshev polynomial of D^-1 A on [a rho, rho] (numpy's Chebyshev
series as the oracle), that polynomial stays below 1 on the finest level's whole spectrum (dense
eigenvalues). (Its V-cycle's symmetry and definiteness: tests/test_multigrid.py; the matrix-free
finest level, its kernels given the factors, against the assembled one: tests/test_multigrid_setup.py;
both at 2 sweeps.)"""

import numpy as np
import pytest
from numpy.polynomial import chebyshev

import particledyn as pd
from particledyn.scenes import get_scene
from particledyn.solvers.multigrid import Multigrid

pytest.importorskip("pyamg")


def _hierarchy(size=24, deformed=False, **options):
    system = get_scene("hanging-cloth").builder(size=size).build(device="cpu", precision="float64")
    h = 200.0 / system.omega_max()
    if deformed:  # a cloth that has swung down and folded
        system.run(pd.ImplicitEuler(preconditioner="jacobi", max_iter=3000), 10 * h, 6)
    state = system.get_state()
    matrix = system.system_matrix(state, -h * h, -h)
    mg = Multigrid(matrix, system.free, system.views(state)[0], max_coarse=16, **options)
    return system, state, h, matrix, mg


def _error_polynomial(mg, mu):
    """The pre-smoother's error factor prod_k (1 - c_k W A) at the eigenvalue mu rho of D^-1 A."""
    return np.prod([1.0 - c * mg.weight * mu for c in mg.sweep_factors(0)], axis=0)


@pytest.mark.parametrize("sweeps, lower", [(2, 0.1), (3, 0.1), (2, 0.3)])
def test_the_sweeps_make_the_chebyshev_polynomial_on_the_interval(sweeps, lower):
    *_, mg = _hierarchy(smoother="chebyshev", sweeps=sweeps, max_sweeps=sweeps, chebyshev_lower=lower)
    assert len(mg.sweep_factors(0)) == sweeps and len(set(mg.sweep_factors(0))) == sweeps
    mu = np.linspace(0.0, 1.0 + lower, 201)
    x = (1.0 + lower - 2.0 * mu) / (1.0 - lower)        # [a, 1] onto [-1, 1], reversed
    t = np.zeros(sweeps + 1)
    t[-1] = 1.0                                          # T_k
    x0 = (1.0 + lower) / (1.0 - lower)
    expected = chebyshev.chebval(x, t) / chebyshev.chebval(x0, t)
    assert np.allclose(_error_polynomial(mg, mu), expected, rtol=0, atol=1e-12)
    inside = (mu >= lower) & (mu <= 1.0)
    assert np.all(np.abs(expected[inside]) <= 1.0 / chebyshev.chebval(x0, t) + 1e-12)


def test_one_sweep_and_jacobi_keep_the_weighted_jacobi_sweep():
    *_, one = _hierarchy(smoother="chebyshev", sweeps=1)
    *_, jacobi = _hierarchy(smoother="jacobi", sweeps=2)
    assert one.sweep_factors(0) == (1.0,)
    assert jacobi.sweep_factors(0) == (1.0, 1.0)
    *_, coarse = _hierarchy(smoother="chebyshev", sweeps=2, chebyshev_levels=1)
    assert set(coarse.sweep_factors(1)) == {1.0} and len(set(coarse.sweep_factors(0))) == 2


@pytest.mark.parametrize("deformed", [False, True])
def test_the_polynomial_stays_below_one_on_the_finest_spectrum(deformed):
    _, _, _, matrix, mg = _hierarchy(size=16, deformed=deformed, smoother="chebyshev", sweeps=2)
    A = matrix.to_scipy().toarray()
    free = np.repeat(mg.free.numpy() != 0.0, 3)
    A = A[np.ix_(free, free)]
    n = A.shape[0] // 3
    Linv = np.zeros_like(A)  # D = L L^T block by block: L^-1 A L^-T has the spectrum of D^-1 A, symmetric
    for i in range(n):
        Linv[3 * i: 3 * i + 3, 3 * i: 3 * i + 3] = np.linalg.inv(np.linalg.cholesky(A[3 * i: 3 * i + 3, 3 * i: 3 * i + 3]))
    lam = np.linalg.eigvalsh(Linv @ A @ Linv.T)
    rho = mg.weight / mg.levels[0].omega                 # the level's estimate of rho(D^-1 A)
    p = _error_polynomial(mg, lam / rho)
    assert lam.min() > 0.0 and np.all(np.abs(p) < 1.0), (lam.max() / rho, np.abs(p).max())

