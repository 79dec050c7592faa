"""The stability estimate of a scene with a softened vortex. The vortex reported no stiffness, so a scene of
particles in a vortex alone had ``max_stable_dt`` = inf for every explicit solver, however strong its core. Its
Jacobian's norm is at most |s| / eps^2 (on the axis); the bound now says so,
held against NumPy's finite-difference Jacobian, and an unsoftened vortex still reports none (the watchdog names
its singular axis)."""

import math

import numpy as np
import pytest

import particledyn as pd


def in_vortex(strength=2.0, softening=0.05, mass=0.5):
    b = pd.Builder()
    b.add_particle((0.01, 0.0, 0.0), mass=mass)
    b.add_force(pd.Vortex((0.0, 0.0, 0.0), axis=(0.0, 1.0, 0.0), strength=strength, softening=softening))
    return b.build(precision="float64")


def test_the_bound_is_the_cores_jacobian_norm_over_the_mass():
    assert in_vortex().omega_max() == pytest.approx(math.sqrt(2.0 / (0.05 ** 2 * 0.5)), rel=1e-12)
    assert in_vortex(strength=-2.0).omega_max() == in_vortex().omega_max()
    assert math.isfinite(in_vortex().max_stable_dt(pd.SymplecticEuler()))


def test_an_unsoftened_or_idle_vortex_reports_no_bound():
    assert in_vortex(softening=0.0).omega_max() == 0.0
    assert in_vortex(strength=0.0).omega_max() == 0.0


def test_the_fields_jacobian_never_exceeds_the_bound():
    """NumPy's central differences of f = s (a x r) / (rho^2 + eps^2), its spectral norm at points from the axis to
    20 eps out, above and beside it; the largest is the bound, on the axis."""
    s, eps, h = 2.0, 0.05, 1e-7
    a = np.array([0.0, 1.0, 0.0])

    def f(x):
        rp = x - np.dot(x, a) * a
        return s * np.cross(a, x) / (np.dot(rp, rp) + eps * eps)

    norms = []
    for rho in np.linspace(0.0, 20 * eps, 401):
        for x in (np.array([rho, 0.3, 0.0]), np.array([rho / math.sqrt(2), -1.0, rho / math.sqrt(2)])):
            jac = np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
            norms.append(np.linalg.norm(jac, 2))
    bound = s / eps ** 2
    assert max(norms) <= bound * (1 + 1e-6)
    assert max(norms) == pytest.approx(bound, rel=1e-6)
