"""The stability estimate of a scene with a softened attractor. The attractor reported no stiffness, so
``max_stable_dt`` was inf for every explicit solver: a particle bound in the core (E = -18.6 J, 2 cm from the
center, s = 1 N m^2, eps = 5 cm) was thrown out to 20 m with E = +8.8 J by symplectic Euler at dt = 0.03 s,
in silence (the pre-flight check let it run). The core is a harmonic well of omega^2 = s / (m eps^3) (the
potential's largest curvature); now the bound says so, the step that threw it out is refused before the first
step, and half the estimate keeps it bound (the bound is linear: a fast passage through the core needs less)."""

import math

import numpy as np
import pytest

import particledyn as pd


def core(strength=1.0, softening=0.05, start=0.02):
    b = pd.Builder()
    b.add_particle((start, 0.0, 0.0), mass=1.0)
    b.add_force(pd.Attractor((0.0, 0.0, 0.0), strength, softening=softening))
    return b.build(precision="float64")


def test_the_bound_is_the_cores_frequency():
    assert core().omega_max() == pytest.approx(math.sqrt(1.0 / 0.05 ** 3), rel=1e-12)
    assert core(strength=-2.0).omega_max() == pytest.approx(math.sqrt(2.0 / 0.05 ** 3), rel=1e-12)


def test_the_potentials_curvature_never_exceeds_the_bound():
    """NumPy's finite-difference Hessian of -s / sqrt(r^2 + eps^2) along r and across it, 0 <= r <= 1 m."""
    s, eps, h = 1.0, 0.05, 1e-5
    r = np.linspace(0.0, 1.0, 2001)
    u = lambda q: -s / np.sqrt(q * q + eps * eps)
    radial = (u(r + h) - 2 * u(r) + u(r - h)) / h ** 2
    across = s / (r * r + eps * eps) ** 1.5
    assert max(np.abs(radial).max(), across.max()) <= s / eps ** 3 * (1 + 1e-6)


@pytest.mark.parametrize("solver", ["symplectic-euler", "verlet", "rk4"])
def test_a_step_within_the_estimate_keeps_the_core_bound(solver):
    s = core()
    dt = 0.5 * s.max_stable_dt(pd.make_solver(solver))  # (a linear bound: the core's stiffness varies along the path)
    assert dt < 0.02
    e0 = s.energy()
    s.run(pd.make_solver(solver), dt, int(2.0 / dt))
    assert s.energy() < 0.0 and np.linalg.norm(s.positions()[0]) < 0.1
    assert abs(s.energy() / e0 - 1.0) < 0.1


def test_the_step_that_threw_the_particle_out_is_refused_before_the_first_step():
    s = core()
    with pytest.raises(pd.InstabilityError, match="largest stable dt"):
        s.run(pd.SymplecticEuler(), 0.03, 10)
    assert s.step_count == 0
