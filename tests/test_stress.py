"""Stiff and extreme cases: survive them or refuse clearly."""

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.slow
def test_cloth_started_from_coincident_points_recovers():
    # |l| = 0 makes l/|l| 0/0: the springs fall back to a deterministic direction and push apart
    b = pd.Builder()
    b.add_cloth_grid(6, 6, 0.1, mass=0.01, stiffness=50.0, damping=0.05)
    system = b.build(precision="float64")
    n = system.particle_count
    y = system.get_state().numpy().reshape(2 * n, 3)
    y[:n] = 0.0  # every particle at the origin
    system.set_state(y)
    springs = system.forces[0]
    assert np.all(np.isfinite(system.deriv_eval().numpy()))
    solver = pd.SymplecticEuler()
    energies = []
    for _ in range(4):
        for _ in range(1000):
            solver.step(system, 2e-4)
        energies.append(system.energy())
    x = system.positions()
    ratio = np.linalg.norm(x[springs.ends[:, 0]] - x[springs.ends[:, 1]], axis=1) / springs.rest_length
    assert abs(ratio.mean() - 1.0) < 0.05 and ratio.min() > 0.5
    assert energies[-1] < energies[0]  # damping takes out the energy of the explosion


def test_coincident_start_is_deterministic():
    def run():
        b = pd.Builder()
        b.add_cloth_grid(4, 4, 0.1, mass=0.01, stiffness=50.0)
        s = b.build()
        y = s.get_state().numpy().reshape(32, 3)
        y[:16] = 0.0
        s.set_state(y)
        for _ in range(50):
            pd.Verlet().step(s, 1e-4)
        return s.get_state().numpy()

    np.testing.assert_array_equal(run(), run())


def mass_ratio_chain(ratio=1e6, count=10, k=1.0):
    """A free chain alternating masses 1 and 1/ratio, one end nailed, slightly stretched."""
    b = pd.Builder()
    x = np.stack([np.arange(count) * 1.0, np.zeros(count), np.zeros(count)], 1)
    masses = np.where(np.arange(count) % 2 == 0, 1.0, 1.0 / ratio)
    idx = b.add_particles(x, None, masses)
    b.add_springs(idx[:-1], idx[1:], k, 0.0, 0.9)
    b.nail(idx[0])
    return b.build(precision="float64")


def test_light_particle_sets_the_stability_limit():
    system = mass_ratio_chain()
    # Gershgorin: omega_max^2 <= max_i 2 sum_j k_ij / m_i, reached at a light inner particle (two springs)
    assert system.omega_max() == pytest.approx(np.sqrt(2 * 2 * 1.0 / 1e-6))
    dt = system.max_stable_dt(pd.Verlet())
    assert dt == pytest.approx(2.0 / np.sqrt(4e6))


@pytest.mark.slow
def test_below_the_limit_stays_bounded_above_it_refuses_clearly():
    safe = mass_ratio_chain()
    dt = safe.max_stable_dt(pd.Verlet())
    solver = pd.Verlet()
    for _ in range(3000):
        solver.step(safe, 0.9 * dt)
    assert np.abs(safe.positions()).max() < 20.0 and np.isfinite(safe.energy())

    wild = mass_ratio_chain()
    with pytest.raises(pd.InstabilityError, match=r"refused before the first step: dt = .* largest stable dt"):
        pd.Verlet().step(wild, 3.0 * dt)  # the pre-flight check refuses it up front
    assert wild.step_count == 0
    wild.check_stability = False  # an experiment past the limit: the watchdog stops it
    wild.blowup_limit = 1e6
    solver = pd.Verlet()
    with pytest.raises(pd.InstabilityError) as info:
        for _ in range(3000):
            solver.step(wild, 3.0 * dt)
    assert info.value.particle % 2 == 1  # a light particle runs away first
    assert "blew up at step" in str(info.value)


@pytest.mark.parametrize("name,limit", [("euler", 2.0), ("symplectic-euler", 2.0), ("rk4", 2.785294)])
def test_strong_drag_sets_the_explicit_step_limit(name, limit):
    # pure drag v' = -(k/m) v: explicit methods are stable for h k/m below the method's real-axis limit
    m, k = 0.01, 5.0
    solver = pd.make_solver(name)

    def run(dt):
        b = pd.Builder()
        b.add_particle((0, 0, 0), (1.0, 0, 0), m)
        b.add_force(pd.Drag(k))
        system = b.build(precision="float64")
        system.check_stability = False  # 1.1x the limit below: the watchdog, not the pre-flight check
        for _ in range(400):
            solver.step(system, dt)
        return system

    dt = run(1e-3).max_stable_dt(solver)
    assert dt == pytest.approx(limit * m / k, rel=1e-6)
    assert abs(run(0.95 * dt).velocities()[0, 0]) < 1.0  # decays
    with pytest.raises(pd.InstabilityError):
        run(1.1 * dt)  # grows by |1 - h c| > 1 per step until the watchdog stops it
