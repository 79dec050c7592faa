"""The fixed-step solvers (particledyn/solvers/explicit.py: Euler, Midpoint, RK4; solvers/symplectic.py:
symplectic Euler, Verlet) and the solver base and registry (solvers/base.py, solvers/__init__.py), against
closed forms and invariants: convergence order, the damped spring, momentum, nails, determinism. The
stability limits are in tests/test_stability.py, the watchdog in tests/test_watchdog.py."""

import numpy as np
import pytest

import particledyn as pd
import reference as ref
from reference import oscillator

EXPLICIT = ["euler", "midpoint", "rk4", "symplectic-euler", "verlet"]
ORDER = {"euler": 1, "midpoint": 2, "rk4": 4, "symplectic-euler": 1, "verlet": 2}


@pytest.mark.parametrize("name", EXPLICIT)
def test_observed_order_on_harmonic_oscillator(name):
    k, m, T = 4.0, 1.0, 2.0
    w = np.sqrt(k / m)
    x0, v0 = np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.2, 0.0])
    exact_x, exact_v = ref.harmonic(x0, v0, w, T)
    errors, dts = [], []
    for steps in (50, 100, 200, 400):
        system = oscillator(k, m, x0, v0)
        system.check_stability = False  # Euler and midpoint are unstable on an undamped spring: short runs
        solver = pd.make_solver(name)
        dt = T / steps
        for _ in range(steps):
            solver.step(system, dt)
        assert system.time == pytest.approx(T)
        err = np.hypot(np.linalg.norm(system.positions()[1] - exact_x), np.linalg.norm(system.velocities()[1] - exact_v) / w)
        errors.append(err)
        dts.append(dt)
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope == pytest.approx(ORDER[name], abs=0.25), (name, errors)


@pytest.mark.parametrize("name", ["rk4", "verlet", "midpoint"])
def test_damped_oscillator_matches_closed_form(name):
    # zeta < 1: x = e^(-zeta w t)[x0 cos(wd t) + (v0 + zeta w x0)/wd sin(wd t)]
    k, m, kd, T = 9.0, 1.0, 1.2, 3.0
    w = 3.0
    zeta = kd / m / (2 * w)
    wd = w * np.sqrt(1 - zeta**2)
    x0, v0 = 0.5, -0.4
    system = oscillator(k, m, (x0, 0, 0), (v0, 0, 0), kd=kd)
    solver = pd.make_solver(name)
    # each method's error at these steps is below 1e-5 by 4x or more (Verlet 2.1e-6 at 1,500, midpoint
    # 5.9e-7 at 1,000); fourth order: its error at 300 steps is far below 1e-5 already
    steps = {"rk4": 300, "midpoint": 1000, "verlet": 1500}[name]
    for _ in range(steps):
        solver.step(system, T / steps)
    exact = np.exp(-zeta * w * T) * (x0 * np.cos(wd * T) + (v0 + zeta * w * x0) / wd * np.sin(wd * T))
    assert system.positions()[1, 0] == pytest.approx(exact, abs=1e-5)


def free_network(rng, precision="float64", device="cpu"):
    n, m = 30, 90
    b = pd.Builder()
    b.add_particles(rng.uniform(-1, 1, (n, 3)), rng.normal(0, 0.5, (n, 3)), rng.uniform(0.5, 2, n))
    a = rng.integers(0, n, m)
    b.add_springs(a, (a + rng.integers(1, n, m)) % n, rng.uniform(5, 20, m), rng.uniform(0, 0.2, m),
                  rng.uniform(0.2, 1.0, m))
    return b.build(device=device, precision=precision)


@pytest.mark.parametrize("name", EXPLICIT)
def test_internal_forces_conserve_linear_momentum(name, device):
    system = free_network(np.random.default_rng(7), device=device)
    system.check_stability = False  # an invariant of every method, stable or not at this dt
    mass = system.masses[:, None]
    p0 = (mass * system.velocities()).sum(0)
    solver = pd.make_solver(name)
    for _ in range(100):
        solver.step(system, 2e-3)
    np.testing.assert_allclose((mass * system.velocities()).sum(0), p0, atol=1e-12)


@pytest.mark.parametrize("name", EXPLICIT)
def test_nailed_particles_stay_exactly_put(name, precision):
    b = pd.Builder()
    grid = b.add_cloth_grid(6, 6, 0.1, origin=(0, 1, 0), mass=0.01, stiffness=50.0, damping=0.05)
    b.nail(grid[0])
    b.add_force(pd.Gravity())
    system = b.build(precision=precision)
    before = system.positions()[grid[0]]
    solver = pd.make_solver(name)
    for _ in range(50):
        solver.step(system, 1e-3)
    np.testing.assert_array_equal(system.positions()[grid[0]], before)
    np.testing.assert_array_equal(system.velocities()[grid[0]], 0.0)
    assert system.positions()[grid[-1], 1].max() < 1.0  # the rest fell


def test_deterministic_bits():
    def run():
        system = free_network(np.random.default_rng(9), precision="float32")
        solver = pd.RK4()
        for _ in range(50):
            solver.step(system, 1e-3)
        return system.get_state().numpy()

    np.testing.assert_array_equal(run(), run())


def test_make_solver_names_and_errors():
    for name, cls in [("euler", pd.Euler), ("midpoint", pd.Midpoint), ("rk4", pd.RK4),
                      ("symplectic-euler", pd.SymplecticEuler), ("verlet", pd.Verlet),
                      ("implicit-euler", pd.ImplicitEuler), ("rk45", pd.RK45)]:
        assert isinstance(pd.make_solver(name), cls)
    with pytest.raises(pd.SceneError, match="unknown solver 'rk5'"):
        pd.make_solver("rk5")
    with pytest.raises(pd.SceneError, match="dt must be finite"):
        pd.RK4().step(oscillator(), -1.0)


def test_solver_keeps_scratch_arrays_between_steps():
    system = oscillator()
    solver = pd.RK4()
    solver.step(system, 1e-3)
    ptrs = [a.ptr for a in solver._buffers]
    for _ in range(5):
        solver.step(system, 1e-3)
    assert [a.ptr for a in solver._buffers] == ptrs
