"""Solvers against closed forms and invariants: convergence order, drag, chain, momentum, nails."""

import numpy as np
import pytest

import particledyn as pd
import reference as ref

EXPLICIT = ["euler", "midpoint", "rk4", "symplectic-euler", "verlet"]
ORDER = {"euler": 1, "midpoint": 2, "rk4": 4, "symplectic-euler": 1, "verlet": 2}


def oscillator(k=4.0, m=1.0, x0=(0.3, 0.0, 0.0), v0=(0.0, 0.2, 0.0), precision="float64", device="cpu", kd=0.0):
    """One particle on a zero-rest spring to a nailed anchor at the origin: x'' = -(k/m) x."""
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle(x0, v0, mass=m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=0.0)
    return b.build(device=device, precision=precision)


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
    for _ in range(3000):
        solver.step(system, T / 3000)
    exact = np.exp(-zeta * w * T) * (x0 * np.cos(wd * T) + (v0 + zeta * w * x0) / wd * np.sin(wd * T))
    assert system.positions()[1, 0] == pytest.approx(exact, abs=1e-5)


def test_projectile_with_linear_drag(device, precision):
    m, kdrag = 2.0, 0.8
    g = np.array([0.0, -9.81, 0.0])
    x0, v0 = np.array([0.0, 1.0, 0.0]), np.array([5.0, 8.0, -1.0])
    b = pd.Builder()
    b.add_particle(x0, v0, m)
    b.add_force(pd.Gravity(g))
    b.add_force(pd.Drag(kdrag))
    system = b.build(device=device, precision=precision)
    solver = pd.RK4()
    for _ in range(200):
        solver.step(system, 0.01)
    x, v = ref.projectile_with_drag(x0, v0, g, kdrag / m, 2.0)
    tol = 1e-5 if precision == "float32" else 1e-10
    np.testing.assert_allclose(system.positions()[0], x, rtol=tol, atol=tol)
    np.testing.assert_allclose(system.velocities()[0], v, rtol=tol, atol=tol)


@pytest.mark.parametrize("name", ["symplectic-euler", "rk4"])
def test_hanging_chain_static_stretch(name):
    # spring i from the bottom carries i m g and stretches by i m g / k
    N, m, k, r, g = 8, 0.05, 200.0, 0.1, 9.81
    b = pd.Builder()
    top = b.add_particle((0, 0, 0), mass=m)
    idx = b.add_particles(np.stack([np.zeros(N), -r * np.arange(1, N + 1), np.zeros(N)], 1), None, m)
    chain = np.concatenate([[top], idx])
    b.add_springs(chain[:-1], chain[1:], k, 0.5, r)
    b.nail(top)
    b.add_force(pd.Gravity((0, -g, 0)))
    b.add_force(pd.Drag(0.5))
    system = b.build(precision="float64")
    solver = pd.make_solver(name)
    for _ in range(5000):
        solver.step(system, 1e-3)
    y = system.positions()[chain, 1]
    stretch = (y[:-1] - y[1:]) - r  # spring j from the top carries N - j masses
    expected = np.arange(N, 0, -1) * m * g / k
    np.testing.assert_allclose(stretch, expected, rtol=1e-6, atol=1e-9)
    assert -y[-1] == pytest.approx(N * r + m * g * N * (N + 1) / (2 * k), rel=1e-7)
    assert np.abs(system.velocities()).max() < 1e-6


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


@pytest.mark.parametrize("name", ["symplectic-euler", "verlet"])
def test_central_forces_conserve_angular_momentum(name):
    rng = np.random.default_rng(8)
    b = pd.Builder()
    n, m = 20, 60
    b.add_particles(rng.uniform(-1, 1, (n, 3)), rng.normal(0, 0.5, (n, 3)), rng.uniform(0.5, 2, n))
    a = rng.integers(0, n, m)
    b.add_springs(a, (a + rng.integers(1, n, m)) % n, rng.uniform(5, 20, m), 0.0, rng.uniform(0.2, 1.0, m))
    system = b.build(precision="float64")

    def angular():
        return (system.masses[:, None] * np.cross(system.positions(), system.velocities())).sum(0)

    L0 = angular()
    solver = pd.make_solver(name)
    for _ in range(200):
        solver.step(system, 2e-3)
    np.testing.assert_allclose(angular(), L0, atol=1e-11)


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


@pytest.mark.parametrize("name", ["rk4", "verlet", "symplectic-euler"])
def test_cloth_in_free_fall_does_not_deform(name):
    b = pd.Builder()
    b.add_cloth_grid(5, 5, 0.1, origin=(0, 2, 0), mass=0.01, stiffness=100.0, damping=0.1)
    b.add_force(pd.Gravity())
    system = b.build(precision="float64")
    x0 = system.positions()
    solver = pd.make_solver(name)
    for _ in range(100):
        solver.step(system, 1e-3)
    x = system.positions()
    d0 = np.linalg.norm(x0[:, None] - x0[None], axis=2)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.testing.assert_allclose(d, d0, atol=1e-12)
    assert x[:, 1].mean() == pytest.approx(2.0 - 0.5 * 9.81 * 0.1**2, abs=1e-3)


def test_deterministic_bits():
    def run():
        system = free_network(np.random.default_rng(9), precision="float32")
        solver = pd.RK4()
        for _ in range(50):
            solver.step(system, 1e-3)
        return system.get_state().numpy()

    np.testing.assert_array_equal(run(), run())


def test_blow_up_raises_instability_error():
    system = oscillator(k=1e6, m=1e-3)
    system.check_stability = False  # past the limit on purpose: the watchdog must stop it
    solver = pd.Euler()
    with pytest.raises(pd.InstabilityError) as info:
        for _ in range(2000):
            solver.step(system, 1e-2)
    e = info.value
    assert e.particle == 1 and e.step > 0 and e.time == pytest.approx(e.step * 1e-2)
    assert f"step {e.step}" in str(e) and "particle 1" in str(e)


def test_a_step_past_the_stability_limit_is_refused_up_front():
    system = oscillator(k=1e6, m=1e-3)
    limit = system.max_stable_dt(pd.Verlet())
    for step in (lambda dt: pd.Verlet().step(system, dt), lambda dt: system.run(pd.Verlet(), dt, 10)):
        with pytest.raises(pd.InstabilityError, match=r"refused before the first step: dt = 0\.01 s is beyond verlet"):
            step(1e-2)
    assert system.step_count == 0 and f"{limit:.4g} s" in str(pytest.raises(pd.InstabilityError, step, 1e-2).value)
    with pytest.raises(pd.InstabilityError, match="euler is unstable at every dt on this scene.*symplectic-euler"):
        pd.Euler().step(system, 1e-6)  # an undamped spring: explicit Euler cannot be stable
    system.run(pd.Verlet(), 0.9 * limit, 10)  # below the limit it runs
    assert system.step_count == 10


def test_euler_is_stable_on_a_damped_spring_below_its_estimate():
    # explicit Euler on a damped spring (zeta < 1): stable for h < 2 zeta / omega = kd / k (Rayleigh damping)
    k, kd, m = 100.0, 0.5, 1.0
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle((0.1, 0, 0), (0.0, 0.3, 0.0), m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=0.0)
    system = b.build(precision="float64")
    limit = system.max_stable_dt(pd.Euler())
    # the Gershgorin omega_max (sqrt(2) omega here) only tightens it; the exact limit is kd / k
    assert 0.5 * kd / k < limit <= kd / k * (1 + 1e-9)
    e0 = system.energy()
    system.run(pd.Euler(), 0.99 * limit, 2000)
    assert system.energy() < e0  # decays


def test_stability_estimate_and_solver_limits():
    system = oscillator(k=400.0, m=1.0)  # omega = 20, Gershgorin bound sqrt(2) * 20
    assert system.omega_max() == pytest.approx(np.sqrt(2) * 20.0)
    assert system.max_stable_dt(pd.RK4()) == pytest.approx(2 * np.sqrt(2) / (np.sqrt(2) * 20.0))
    assert system.max_stable_dt(pd.Verlet()) == pytest.approx(2.0 / (np.sqrt(2) * 20.0))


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
