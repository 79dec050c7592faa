"""The multigrid-preconditioned implicit solve (particledyn/solvers/multigrid.py): the V-cycle is a
symmetric positive definite preconditioner, both preconditioners reach the tolerance by a residual
recomputed in float64 from the assembled matrix, the iterations stay bounded as the cloth is refined
and the step grows, and the nails stay put."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.scenes import get_scene
from particledyn.solvers.multigrid import Multigrid


def _cloth(size, precision="float32"):
    return get_scene("hanging-cloth").builder(size=size).build(device="cpu", precision=precision)


def _step_residual(system, solver, h):
    """One step; (relative residual |S (b - A dv)| / |S b| in float64 from the assembled matrix at the
    step's start, CG iterations)."""
    y0 = system.get_state().numpy().copy()
    solver.step(system, h)
    pcg = solver._work[2]
    b, dv = pcg.b.numpy().astype(np.float64), pcg.dv.numpy().astype(np.float64)
    state = wp.array(y0, dtype=system.precision.scalar, device="cpu")
    A = system.system_matrix(state, -h * h, -h).to_scipy()
    free = system.free.numpy().astype(np.float64)[:, None]
    r = (b - (A @ dv.reshape(-1)).reshape(-1, 3)) * free
    return np.linalg.norm(r) / np.linalg.norm(b * free), solver.last_iterations


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("preconditioner", ["multigrid", "jacobi"])
def test_both_preconditioners_reach_the_tolerance(precision, preconditioner):
    system = _cloth(24, precision)
    tol = 1e-5 if precision == "float32" else 1e-10
    solver = pd.ImplicitEuler(tol=tol, preconditioner=preconditioner)
    h = 100.0 / system.omega_max()
    for _ in range(2):
        residual, iterations = _step_residual(system, solver, h)
        # the recursive residual stops at tol; the true one is within rounding of it
        assert residual <= (4.0 if precision == "float32" else 1.5) * tol, (residual, iterations)


def _positions(system, state):
    return system.views(state)[0]


@pytest.mark.parametrize("near_null", ["rigid", "translations"])
@pytest.mark.parametrize("deformed", [False, True])
@pytest.mark.parametrize("sweeps, max_sweeps", [(1, 8), (2, 8), (3, 2)])
def test_vcycle_is_symmetric_positive_definite(near_null, deformed, sweeps, max_sweeps):
    system = _cloth(32, "float64")
    h = 200.0 / system.omega_max()
    if deformed:  # a cloth that has swung down and folded: the rotations about moved centroids
        system.run(pd.ImplicitEuler(preconditioner="jacobi", max_iter=3000), 10 * h, 6)
    state = system.get_state()
    # (2 sweeps: the finest level's Chebyshev smoother, the default)
    mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, _positions(system, state),
                   near_null=near_null, sweeps=sweeps, max_sweeps=max_sweeps)
    assert len(mg.levels) >= 2
    # (the finest level takes sweeps, the coarser ones sweeps 2^l up to max_sweeps)
    assert [mg.level_sweeps(l) for l in range(len(mg.levels))] == \
        [sweeps] + [min(max_sweeps, sweeps * 2 ** l) for l in range(1, len(mg.levels))]
    assert mg.block_sizes[1] == (6 if near_null == "rigid" else 3)
    n = system.particle_count
    free = system.free.numpy()[:, None]
    rng = np.random.default_rng(3)

    def B(r):
        z = wp.zeros(n, dtype=wp.vec3d, device="cpu")
        mg.apply(wp.array(r, dtype=wp.vec3d, device="cpu"), z)
        return z.numpy()

    for _ in range(4):
        u, v = rng.standard_normal((2, n, 3)) * free
        bu, bv = B(u), B(v)
        assert abs(np.vdot(u, bv) - np.vdot(bu, v)) <= 1e-12 * np.linalg.norm(u) * np.linalg.norm(bv)
        assert np.vdot(v, bv) > 0.0 and np.vdot(u, bu) > 0.0
        assert np.all(bv[free[:, 0] == 0.0] == 0.0)  # the nails' filter


def _iterations(size, omega_dt, steps=3, preconditioner="multigrid"):
    system = _cloth(size)
    solver = pd.ImplicitEuler(preconditioner=preconditioner)
    h = omega_dt / system.omega_max()
    got = []
    for _ in range(steps):
        system.run(solver, h, 1)
        got.append(solver.last_iterations)
    return max(got)


def test_iterations_stay_bounded_as_the_cloth_is_refined():
    coarse, fine = _iterations(32, 200.0), _iterations(64, 200.0)
    assert fine <= 30 and fine <= 1.25 * coarse, (coarse, fine)


def test_iterations_stay_bounded_as_the_step_grows():
    small, large = _iterations(32, 20.0), _iterations(32, 200.0)
    jacobi_small, jacobi_large = _iterations(32, 20.0, preconditioner="jacobi"), _iterations(32, 200.0,
                                                                                             preconditioner="jacobi")
    # block Jacobi grows about as sqrt(omega_max dt) (2.2x here); the multigrid less, from far fewer
    assert jacobi_large >= 2.0 * jacobi_small
    assert large <= 30 and large <= 1.8 * small and large / small < jacobi_large / jacobi_small, (small, large)
    assert 5 * large < jacobi_large


def test_nails_stay_exactly_put():
    system = _cloth(32)
    nailed = system.free.numpy() == 0.0
    x0 = system.positions()[nailed].copy()
    solver = pd.ImplicitEuler(preconditioner="multigrid")
    system.run(solver, 200.0 / system.omega_max(), 4)
    assert np.array_equal(system.positions()[nailed], x0)
    assert not np.array_equal(system.positions()[~nailed], _cloth(32).positions()[~nailed])
    assert np.all(system.velocities()[nailed] == 0.0)


def test_auto_keeps_block_jacobi_on_small_scenes_bit_for_bit():
    a, b = _cloth(16), _cloth(16)
    h = 200.0 / a.omega_max()
    a.run(pd.ImplicitEuler(), h, 3)
    b.run(pd.ImplicitEuler(preconditioner="jacobi"), h, 3)
    assert np.array_equal(a.positions(), b.positions())


def test_bad_preconditioner_is_refused():
    with pytest.raises(pd.SceneError, match="preconditioner"):
        pd.ImplicitEuler(preconditioner="ilu")
    with pytest.raises(pd.SceneError, match="refresh_every"):
        pd.ImplicitEuler(refresh_every=0)
