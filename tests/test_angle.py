"""Angle springs (particledyn/forces/angle.py) through deriv_eval: forces against the numerical
gradient of the NumPy energy, damping against the bending rate."""

import numpy as np
import pytest

import particledyn as pd
import reference as ref


def test_angle_spring_forces_are_minus_energy_gradient(device):
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (9, 3))
    elems = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8], [2, 4, 6]])
    k = np.array([1.0, 2.0, 0.5, 3.0])
    theta0 = np.array([np.pi, 2.0, 0.5, 1.5])
    b = pd.Builder()
    b.add_particles(x, None, 1.0)
    b.add_angle_springs(elems[:, 0], elems[:, 1], elems[:, 2], k, 0.0, theta0)
    system = b.build(device=device, precision="float64")
    f = system.deriv_eval().numpy()[27:].reshape(9, 3)
    h = 1e-6
    grad = np.zeros_like(x)
    for p in range(9):  # finite differences on a tiny oracle scene: a loop over 27 coordinates is fine here
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[p, c] += h
            xm[p, c] -= h
            grad[p, c] = (ref.angle_energy(xp, elems, k, theta0) - ref.angle_energy(xm, elems, k, theta0)) / (2 * h)
    np.testing.assert_allclose(f, -grad, rtol=1e-6, atol=1e-7)
    # internal forces: no net force and no net torque
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(x, f).sum(0), 0.0, atol=1e-12)
    assert system.potential_energy() == pytest.approx(ref.angle_energy(x, elems, k, theta0), rel=1e-12)


def test_angle_spring_damping_opposes_bending_rate():
    # kd * dtheta/dt: moving the end to open the angle gives a force that resists the opening
    b = pd.Builder()
    b.add_particles([[1, 0, 0], [0, 0, 0], [0, 1, 0]], [[0, -1, 0], [0, 0, 0], [0, 0, 0]], 1.0)
    b.add_angle_springs([0], [1], [2], 0.0, 2.0, np.pi / 2)
    f = b.build(precision="float64").deriv_eval().numpy()[9:].reshape(3, 3)
    # theta increases at rate |v|/|u| = 1 rad/s: force on particle 0 is +kd * 1 * (grad theta = -y/1) -> +y
    np.testing.assert_allclose(f[0], [0, 2.0, 0], atol=1e-12)
    np.testing.assert_allclose(f.sum(0), 0, atol=1e-12)
