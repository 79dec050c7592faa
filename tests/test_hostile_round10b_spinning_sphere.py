"""A sphere collider spinning about its center. A sphere turned about its center is the same sphere: without
friction its spin can do nothing to a particle. The response works in the frame turning with the shape, where
a particle at rest moves along an arc of the spin's angle a step; the swept test took the chord of that arc,
which cuts into the sphere, and bounced the particle off the chord's entry: a particle dropped onto a
frictionless sphere spinning at 100 rad/s (dt = 1 ms) was thrown up at 4.5 m/s, at 1000 rad/s off at
680 m/s. Now a sphere's swept test follows the step's own straight path (the frame moving with its center),
and its curvature test the motion relative to that frame; the spin acts through friction only."""

import numpy as np
import pytest

import particledyn as pd


def drop(spin, friction=0.0, restitution=0.0, path="run", steps=300):
    b = pd.Builder()
    b.add_particle((0.1, 0.55, 0.0), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sphere((0.0, 0.0, 0.0), 0.5, restitution=restitution, friction=friction, angular_velocity=(0.0, 0.0, spin))
    s = b.build(precision="float64")
    solver = pd.SymplecticEuler()
    if path == "run":
        s.run(solver, 1e-3, steps)
    else:
        for _ in range(steps):
            solver.step(s, 1e-3)
    return s.positions()[0], s.velocities()[0]


@pytest.mark.parametrize("spin", [100.0, 1000.0, -3000.0])
@pytest.mark.parametrize("path", ["run", "step"])
def test_a_frictionless_spin_does_nothing(spin, path):
    still_x, still_v = drop(0.0, path=path)
    x, v = drop(spin, path=path)
    assert np.linalg.norm(x - still_x) < 1e-6, (x, still_x)
    assert np.linalg.norm(v - still_v) < 1e-4, (v, still_v)


@pytest.mark.parametrize("spin", [30.0, 300.0])
def test_friction_drags_a_particle_along_without_throwing_it(spin):
    """Resting on top (mu = 0.5): the surface drags it at most mu g along; it never leaves faster than gravity
    and friction could make it (|v| <= (1 + mu) g t), and the two paths agree."""
    x, v = drop(spin, friction=0.5, steps=100)
    assert np.linalg.norm(v) <= 1.5 * 9.81 * 0.1 + 1e-6, v
    xs, vs = drop(spin, friction=0.5, steps=100, path="step")
    assert np.array_equal(x, xs) and np.array_equal(v, vs)


@pytest.mark.parametrize("spin", [5.0, 1000.0])
def test_friction_drags_a_resting_particle_at_mu_g(spin):
    """Resting on top, the surface sliding under it faster than it moves: kinetic friction accelerates it at
    mu g along the surface's motion (at 5 rad/s it took the particle for one flying off: its curvature test read the
    velocity relative to the turning surface, (w r)^2 / r = 12.5 m/s^2 > g, and friction never acted)."""
    b = pd.Builder()
    b.add_particle((0.0, 0.5, 0.0), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sphere((0.0, 0.0, 0.0), 0.5, restitution=0.0, friction=1.0, angular_velocity=(0.0, 0.0, spin))
    s = b.build(precision="float64")
    s.run(pd.SymplecticEuler(), 1e-3, 20)
    assert s.velocities()[0][0] == pytest.approx(-9.81 * 0.02, rel=0.01)  # (the top moves along -x: w x r)
