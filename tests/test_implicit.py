"""ImplicitEuler (Baraff & Witkin) against closed forms, a dense NumPy solve and finite differences. Its
fast path (system.run) is held to this reference step in tests/test_fastpath_implicit.py."""

import math

import numpy as np
import pytest
import warp as wp

import particledyn as pd
import reference as ref
from reference import dense_backward_euler, random_network, tight
from particledyn.scenes.stiff import stiff_cloth


def anchored_spring(x0, v0, k=100.0, m=1.0, kd=0.0, rest=0.0, precision="float64", device="cpu"):
    """One free particle on a spring to a nailed anchor at the origin."""
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle(x0, v0, mass=m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=rest)
    return b.build(device=device, precision=precision)


# --- the linear spring: exact damping factor, order 1 ------------------------------------------------


@pytest.mark.parametrize("rest", [0.0, 0.5])
def test_phase_space_norm_shrinks_by_exact_factor(device, precision, rest):
    k, m, h = 100.0, 1.0, 0.05
    w = math.sqrt(k / m)
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    # rest 0: any direction; rest 0.5: displacement and velocity along the spring's axis (linear there)
    x0 = axis * (rest + 0.1) if rest else np.array([0.1, -0.05, 0.02])
    v0 = axis * 0.3 if rest else np.array([0.0, 0.4, 0.1])
    system = anchored_spring(x0, v0, k, m, rest=rest, precision=precision, device=device)
    solver = pd.ImplicitEuler(tol=tight(precision))

    def norm():
        u = system.positions()[1].astype(np.float64) - axis * rest
        return math.sqrt(w * w * u @ u + system.velocities()[1].astype(np.float64) @ system.velocities()[1])

    factor = 1.0 / math.sqrt(1.0 + (w * h) ** 2)
    before = norm()
    for _ in range(10):
        solver.step(system, h)
        after = norm()
        assert after / before == pytest.approx(factor, rel=1e-12 if precision == "float64" else 2e-5)
        before = after
    assert solver.last_residual <= solver.tol


@pytest.mark.slow
def test_first_order_in_a_dt_sweep():
    k, m, T = 4.0, 1.0, 2.0
    w = math.sqrt(k / m)
    x0, v0 = np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.2, 0.0])
    exact_x, exact_v = ref.harmonic(x0, v0, w, T)
    dts, errors = [], []
    for steps in (100, 200, 400, 800):
        system = anchored_spring(x0, v0, k, m)
        solver = pd.make_solver("implicit-euler", tol=1e-12)
        for _ in range(steps):
            solver.step(system, T / steps)
        assert system.time == pytest.approx(T)
        dts.append(T / steps)
        errors.append(np.hypot(np.linalg.norm(system.positions()[1] - exact_x),
                               np.linalg.norm(system.velocities()[1] - exact_v) / w))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope == pytest.approx(1.0, abs=0.1)


# --- the CG solve against a dense NumPy solve of the same linear system ----------------------------


def test_cg_matches_dense_solve(device, precision):
    x, v, ends, ks, kd, rest, m, nailed = random_network()
    k_drag, g, h = 0.3, np.array([0.0, -9.81, 0.0]), 0.05
    b = pd.Builder()
    b.add_particles(x, v, m)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.nail(np.flatnonzero(nailed))
    b.add_force(pd.Gravity(g))
    b.add_force(pd.Drag(k_drag))
    system = b.build(device=device, precision=precision)
    solver = pd.ImplicitEuler(tol=tight(precision))
    solver.step(system, h)
    x1, v1 = dense_backward_euler(x, v, ends, ks, kd, rest, m, nailed, k_drag, g, h)
    tol = 1e-9 if precision == "float64" else 2e-4
    np.testing.assert_allclose(system.velocities(), v1, rtol=tol, atol=tol * np.abs(v1).max())
    np.testing.assert_allclose(system.positions(), x1, rtol=tol, atol=tol)
    assert np.array_equal(system.positions()[nailed], x[nailed].astype(system.positions().dtype))
    assert 1 <= solver.last_iterations <= 3 * (~nailed).sum()


# --- the forces' Jacobian products against finite differences of their forces ---------------------


def forces_at(system, state):
    system.deriv_eval(state)
    return system.forces_accumulated.numpy().astype(np.float64).copy()


def test_jacobian_products_match_finite_differences():
    x, v, ends, ks, kd, _, m, _ = random_network(seed=5)
    rest = 0.8 * np.linalg.norm(x[ends[:, 0]] - x[ends[:, 1]], axis=1)  # all stretched: no clamp
    rest[0] = 0.0
    b = pd.Builder()
    b.add_particles(x, v, m)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.add_force(pd.Drag(0.7))
    b.add_force(pd.Wind((1.0, 0.0, 0.5), 0.4))
    b.add_force(pd.Gravity())
    system = b.build(precision="float64")
    assert all(force.has_jacobian for force in system.forces)
    n = len(x)
    p = np.random.default_rng(1).normal(size=(n, 3))
    eps = 1e-6
    for part, kx, kv in ((0, 1.0, 0.0), (1, 0.0, 1.0)):
        y = np.concatenate([x, np.zeros_like(v) if part == 0 else v])  # at v = 0 the dropped term vanishes
        plus, minus = y.copy(), y.copy()
        plus[part * n : (part + 1) * n] += eps * p
        minus[part * n : (part + 1) * n] -= eps * p
        fd = (forces_at(system, wp.array(plus.reshape(-1), dtype=wp.float64))
              - forces_at(system, wp.array(minus.reshape(-1), dtype=wp.float64))) / (2 * eps)
        state = wp.array(y.reshape(-1), dtype=wp.float64)
        out = system.jacobian_product(state, wp.array(p, dtype=wp.vec3d), kx, kv, wp.zeros(n, dtype=wp.vec3d))
        np.testing.assert_allclose(out.numpy(), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
        # the diagonal blocks are the same Jacobian's blocks: check them against unit probes of particle 0
        diag = system.jacobian_diagonal(state, kx, kv, wp.zeros(n, dtype=wp.mat33d))
        for axis in range(3):
            probe = np.zeros((n, 3))
            probe[0, axis] = 1.0
            col = system.jacobian_product(state, wp.array(probe, dtype=wp.vec3d), kx, kv, wp.zeros(n, dtype=wp.vec3d))
            np.testing.assert_allclose(diag.numpy()[0][:, axis], col.numpy()[0], rtol=1e-12, atol=1e-12)


def test_forces_without_jacobian_are_explicit():
    @wp.func
    def push(x: wp.vec3d, v: wp.vec3d, t: wp.float64):
        return wp.vec3d(wp.float64(2.0), wp.float64(0.0), wp.float64(-1.0))

    b = pd.Builder()
    b.add_particle((0, 0, 0), (1.0, 0.0, 0.0), mass=0.5)
    b.add_force(pd.Field(push))
    system = b.build(precision="float64")
    assert not system.forces[0].has_jacobian
    h = 0.1
    pd.ImplicitEuler().step(system, h)
    v1 = np.array([1.0, 0.0, 0.0]) + h * np.array([2.0, 0.0, -1.0]) / 0.5
    np.testing.assert_allclose(system.velocities()[0], v1, rtol=1e-14)
    np.testing.assert_allclose(system.positions()[0], h * v1, rtol=1e-14)


# --- stiff scenes ----------------------------------------------------------------------------------


def test_stiff_cloth_stays_bounded_at_a_large_step(device, precision):
    system = stiff_cloth(size=8).build(device=device, precision=precision)
    dt = 1e-2
    assert pd.RK4().stability_limit / system.omega_max() < dt / 20  # explicit solvers would blow up
    assert system.max_stable_dt(pd.ImplicitEuler()) == math.inf
    solver = pd.ImplicitEuler(tol=1e-5)
    e0 = system.energy()
    x0 = system.positions()
    for _ in range(100):
        solver.step(system, dt)
    x = system.positions()
    assert np.isfinite(x).all()
    assert np.abs(x - x0).max() < 0.5 * math.sqrt(2) + 1e-3   # within the pinned cloth's reach (width 0.5)
    assert np.abs(system.velocities()).max() < 5.0
    assert system.energy() < e0
    # the stiff springs barely stretch: every structural spring within 1 % of its rest length
    springs = system.forces[0]
    lengths = np.linalg.norm(x[springs.ends[:, 0]] - x[springs.ends[:, 1]], axis=1)
    assert np.abs(lengths / springs.rest_length - 1.0).max() < 0.01


def test_hanging_chain_settles_to_static_stretch(precision):
    count, m, k, r, g = 6, 0.1, 200.0, 0.1, 9.81
    b = pd.Builder()
    x = np.zeros((count + 1, 3))
    x[:, 1] = -r * np.arange(count + 1)
    idx = b.add_particles(x, None, m)
    b.nail(idx[0])
    b.add_springs(idx[:-1], idx[1:], k, 0.5, r)
    b.add_force(pd.Gravity((0.0, -g, 0.0)))
    system = b.build(precision=precision)
    solver = pd.ImplicitEuler(tol=tight(precision))
    for _ in range(150):
        solver.step(system, 0.05)
    y = system.positions()[:, 1].astype(np.float64)
    stretch = -np.diff(y) - r                     # spring j joins particle j to j + 1 (top first)
    from_bottom = np.arange(count, 0, -1)         # spring j carries the count - j particles below it
    expected = from_bottom * m * g / k
    np.testing.assert_allclose(stretch, expected, rtol=1e-8 if precision == "float64" else 2e-3)


# --- reporting ---------------------------------------------------------------------------------------


def test_non_converging_solve_is_reported(device):
    system = stiff_cloth(size=6).build(device=device, precision="float64")
    x0, t0 = system.positions(), system.time
    solver = pd.ImplicitEuler(tol=1e-12, max_iter=1)
    with pytest.raises(pd.ConvergenceError, match="did not converge") as info:
        solver.step(system, 1e-2)
    assert isinstance(info.value, pd.InstabilityError)
    assert info.value.iterations == 1 and info.value.residual > 1e-12
    assert 0 <= info.value.particle < system.particle_count
    assert solver.last_iterations == 1
    np.testing.assert_array_equal(system.positions(), x0)   # the step was not taken
    assert system.time == t0


def test_deterministic_run_after_run(device):
    runs = []
    for _ in range(2):
        system = stiff_cloth(size=6).build(device=device)
        solver = pd.ImplicitEuler(tol=1e-5)
        for _ in range(5):
            solver.step(system, 1 / 60)
        runs.append(system.get_state().numpy())
    assert np.array_equal(runs[0], runs[1])


def test_options_are_checked():
    for bad in ({"tol": 0.0}, {"tol": 2.0}, {"max_iter": 0}, {"check_every": 0}):
        with pytest.raises(pd.SceneError):
            pd.make_solver("implicit-euler", **bad)


def test_batched_convergence_checks_give_the_same_bits(device):
    # The CUDA default reads convergence back every 10 iterations; iterations past convergence
    # within a batch must do nothing, so any batch size gives the same state bit for bit.
    results = []
    for every in (1, 7):
        system = stiff_cloth(8).build(device=device)
        solver = pd.ImplicitEuler(tol=1e-5, check_every=every)
        iterations = []
        for _ in range(3):
            solver.step(system, 1 / 60)
            iterations.append(solver.last_iterations)
        results.append((system.get_state().numpy(), iterations))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    assert results[0][1] == results[1][1]
