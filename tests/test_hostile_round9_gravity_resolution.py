"""A free particle at rest far from the origin under gravity, in float32. ``validate.step_resolution``
took each particle's step from its velocity at the start: at rest that is 0, so the check passed, and
the first steps' fall (``g dt^2`` = 0.98 mm at dt = 10 ms, under the 1 m that float32 resolves at
y = 1e7 m) was rounded away, in silence: the particle hung there though its velocity grew. Now the
check also takes the step from the velocity after one step of the scene's gravity (exact: constant);
ordinary scenes, and the same particle in float64, still run."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth
from particledyn.sandbox import Sandbox

G = 9.81


def resting(y, precision, g=(0.0, -G, 0.0)):
    b = pd.Builder()
    b.add_particle((0.0, y, 0.0) if g[1] else (y, 0.0, 0.0), mass=1.0)  # (far along gravity)
    b.add_force(pd.Gravity(g))
    return b.build(device="cpu", precision=precision)


@pytest.mark.parametrize("g", [(0.0, -G, 0.0), (G, 0.0, 0.0)], ids=["down", "sideways"])
def test_a_far_particle_at_rest_under_gravity_is_refused_by_name(g):
    """(Before: 10 steps ran, the particle where it started, its velocity -0.98 m/s.)"""
    system = resting(1e7, "float32", g)
    axis = "y" if g[1] else "x"
    with pytest.raises(pd.SceneError, match=rf"particle 0 is at {axis} = 1e\+07 m, where float32 resolves only 1 m.*"
                                            rf"v_{axis} = -?0\.0981 m/s after one step of gravity, dt = 0\.01 s"):
        system.run(pd.SymplecticEuler(), 1e-2, 10)
    assert system.step_count == 0


def test_the_same_particle_falls_in_float64_as_the_closed_form():
    system = resting(1e7, "float64")
    n, dt = 10, 1e-2
    system.run(pd.SymplecticEuler(), dt, n)
    # symplectic Euler from rest: y_n = y_0 - g dt^2 n (n + 1) / 2
    assert system.positions()[0, 1] - 1e7 == pytest.approx(-G * dt * dt * n * (n + 1) / 2, rel=1e-6)


@pytest.mark.parametrize("y,dt", [(1.0, 1e-3), (1000.0, 1e-2), (1e7, 1e-3)])
def test_near_or_slow_particles_at_rest_still_run(y, dt):
    system = resting(y, "float32")  # (1e7 at dt = 1 ms: g dt^2 = 9.8 um, below what the check resolves at 1 m)
    system.run(pd.SymplecticEuler(), dt, 3)
    assert np.isfinite(system.positions()).all()


def test_a_cloth_under_gravity_still_runs():
    system = small_cloth().build(device="cpu", precision="float32")
    start = system.positions()
    system.run(pd.SymplecticEuler(), 1e-3, 5)
    assert (system.positions()[-1, 1] < start[-1, 1]) and np.isfinite(system.positions()).all()


def test_the_sandbox_refuses_a_far_particle_at_rest_too():
    s = Sandbox(frame_dt=0.1, substeps=1)
    with pytest.raises(pd.SceneError, match=r"create: particle 0 is at y = 1e\+07 m.*after one step of gravity"):
        s.create(0.0, 1e7)
    assert s.particle_count == 0
