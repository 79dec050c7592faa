"""The spatial and velocity fields (particledyn/forces/fields.py: user fields, wind, attractor,
vortex) through deriv_eval, against NumPy oracles and their energy's gradient."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
import reference as ref

TOL = {"float32": dict(rtol=2e-4, atol=2e-4), "float64": dict(rtol=1e-11, atol=1e-11)}


def test_field_matches_numpy(device, precision):
    @wp.func
    def swirl(x: wp.vec3, v: wp.vec3, t: float):
        return wp.vec3(-x[2], wp.sin(t) * x[1], x[0]) - 0.5 * v

    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (30, 3))
    v = rng.normal(size=(30, 3))
    b = pd.Builder()
    b.add_particles(x, v, 2.0)
    b.add_force(pd.Field(swirl))
    system = b.build(device=device, precision=precision)
    t = 0.7
    f = np.stack([-x[:, 2], np.sin(t) * x[:, 1], x[:, 0]], 1) - 0.5 * v
    got = system.deriv_eval(t=t).numpy()
    np.testing.assert_allclose(got, ref.deriv(x, v, np.full(30, 2.0), np.zeros(30, bool), f), rtol=1e-5, atol=1e-6)


def test_generic_field_runs_in_float64():
    from typing import Any

    @wp.func
    def tiny(x: Any, v: Any, t: Any):
        return x * type(t)(1.0e-9)  # below float32 resolution relative to x

    b = pd.Builder()
    b.add_particle((1.0, 0, 0), mass=1.0)
    b.add_force(pd.Field(tiny))
    d = b.build(precision="float64").deriv_eval().numpy()
    assert d[3] == pytest.approx(1e-9, rel=1e-12)


def test_builtin_fields_match_numpy(device, precision):
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (25, 3))
    v = rng.normal(size=(25, 3))
    wind, c = np.array([3.0, 0.0, 1.0]), 0.2
    center, s, eps = np.array([0.1, 0.2, -0.3]), 0.5, 0.1
    axis = np.array([0.0, 0.0, 2.0])
    b = pd.Builder()
    b.add_particles(x, v, 1.0)
    b.add_force(pd.Wind(wind, c))
    b.add_force(pd.Attractor(center, s, eps))
    b.add_force(pd.Vortex(center, axis, 0.3, eps))
    system = b.build(device=device, precision=precision)
    d = center - x
    r2 = (d**2).sum(1) + eps**2
    a = axis / np.linalg.norm(axis)
    r = x - center
    rp = r - (r @ a)[:, None] * a
    f = c * (wind - v) + s * d / (r2 * np.sqrt(r2))[:, None] + 0.3 * np.cross(a, r) / ((rp**2).sum(1) + eps**2)[:, None]
    np.testing.assert_allclose(system.deriv_eval().numpy()[75:], f.reshape(-1), **TOL[precision])


def test_attractor_force_is_minus_gradient_of_its_energy():
    rng = np.random.default_rng(6)
    x = rng.uniform(-1, 1, (5, 3))
    c, s, eps = np.array([0.2, -0.1, 0.3]), 0.7, 0.2

    def energy(x):
        return float(np.sum(-s / np.sqrt(((c - x) ** 2).sum(1) + eps**2)))

    b = pd.Builder()
    b.add_particles(x, None, 1.0)
    b.add_force(pd.Attractor(c, s, eps))
    system = b.build(precision="float64")
    assert system.potential_energy() == pytest.approx(energy(x), rel=1e-12)
    h, grad = 1e-6, np.zeros_like(x)
    for p in range(5):  # finite differences on a 5-particle oracle scene
        for k in range(3):
            d = np.zeros_like(x)
            d[p, k] = h
            grad[p, k] = (energy(x + d) - energy(x - d)) / (2 * h)
    np.testing.assert_allclose(system.deriv_eval().numpy()[15:].reshape(5, 3), -grad, rtol=1e-6, atol=1e-8)
