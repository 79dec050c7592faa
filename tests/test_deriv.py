"""deriv_eval against an independent NumPy oracle, and Witkin's solver interface."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
import reference as ref

TOL = {"float32": dict(rtol=2e-4, atol=2e-4), "float64": dict(rtol=1e-11, atol=1e-11)}


def random_network(rng, n=40, m=120, nail_count=5):
    x = rng.uniform(-1, 1, (n, 3))
    v = rng.normal(0, 1, (n, 3))
    mass = rng.uniform(0.5, 2.0, n)
    a = rng.integers(0, n, m)
    b = (a + rng.integers(1, n, m)) % n  # never a == b
    ends = np.stack([a, b], 1)
    ks = rng.uniform(10, 100, m)
    kd = rng.uniform(0, 1, m)
    rest = rng.uniform(0.1, 1.0, m)
    rest[:10] = 0.0  # zero-rest springs take the smooth law
    nailed = np.zeros(n, bool)
    nailed[rng.choice(n, nail_count, replace=False)] = True
    return x, v, mass, ends, ks, kd, rest, nailed


def build_network(rng, device, precision, gravity=(0, -9.81, 0), drag=0.3):
    x, v, mass, ends, ks, kd, rest, nailed = random_network(rng)
    b = pd.Builder()
    b.add_particles(x, v, mass)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.nail(np.flatnonzero(nailed))
    b.add_force(pd.Gravity(gravity))
    b.add_force(pd.Drag(drag))
    system = b.build(device=device, precision=precision)
    v = np.where(nailed[:, None], 0.0, v)
    f = ref.spring_forces(x, v, ends, ks, kd, rest) + mass[:, None] * np.asarray(gravity) - drag * v
    return system, ref.deriv(x, v, mass, nailed, f)


def test_deriv_eval_matches_numpy(device, precision):
    rng = np.random.default_rng(1)
    system, expected = build_network(rng, device, precision)
    got = system.deriv_eval().numpy()
    assert got.shape == (system.dim,)
    np.testing.assert_allclose(got, expected, **TOL[precision])


def test_deriv_eval_at_given_state_and_nailed_rows_zero(device):
    rng = np.random.default_rng(2)
    system, _ = build_network(rng, device, "float64")
    n = system.particle_count
    x = rng.uniform(-1, 1, (n, 3))
    v = rng.normal(0, 1, (n, 3))
    state = wp.array(np.concatenate([x, v]).reshape(-1), dtype=wp.float64, device=device)
    out = wp.empty_like(state)
    d = system.deriv_eval(state, 0.0, out=out).numpy().reshape(2 * n, 3)
    nailed = system.nailed
    assert np.all(d[:n][nailed] == 0.0) and np.all(d[n:][nailed] == 0.0)
    np.testing.assert_array_equal(d[:n][~nailed], v[~nailed])
    # the system's own state is untouched by evaluating elsewhere
    assert not np.allclose(system.positions(), x)


def test_state_interface_roundtrip(device, precision):
    b = pd.Builder()
    b.add_particles(np.arange(12.0).reshape(4, 3), np.ones((4, 3)), 1.0)
    system = b.build(device=device, precision=precision)
    assert system.dim == 24 and system.particle_count == 4
    s = system.get_state()
    assert isinstance(s, wp.array) and s.shape == (24,)
    np.testing.assert_array_equal(s.numpy()[:12], np.arange(12.0))
    np.testing.assert_array_equal(s.numpy()[12:], 1.0)
    new = np.random.default_rng(0).normal(size=(8, 3))
    system.set_state(new)  # (2n, 3) numpy
    np.testing.assert_allclose(system.positions(), new[:4], rtol=1e-6)
    np.testing.assert_allclose(system.velocities(), new[4:], rtol=1e-6)
    system.set_state(s)  # flat Warp array back
    np.testing.assert_array_equal(system.get_state().numpy(), s.numpy())
    with pytest.raises(pd.SceneError, match="dim = 24"):
        system.set_state(np.zeros(5))
    vec = wp.array(new, dtype=system.precision.vec3, device=device)  # (2n,) of vec3
    system.set_state(vec)
    np.testing.assert_allclose(system.velocities(), new[4:], rtol=1e-6)
    with pytest.raises(pd.SceneError, match="particle 2 is not finite|particle 2"):
        bad = new.copy()
        bad[2, 1] = np.nan
        system.set_state(bad)


def test_positions_are_copies_not_views():
    b = pd.Builder()
    b.add_particle((0, 1, 0), (1, 0, 0))
    system = b.build()
    p = system.positions()
    pd.Euler().step(system, 0.1)
    assert p[0, 0] == 0.0 and system.positions()[0, 0] != 0.0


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


def test_nailed_particle_derivative_is_zero_even_under_a_singular_force():
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    b.add_particle((1, 0, 0))
    b.nail(0)
    b.add_force(pd.Attractor((0, 0, 0), 1.0, softening=0.0))  # infinite at particle 0
    d = b.build().deriv_eval().numpy()
    np.testing.assert_array_equal(d[[0, 1, 2, 6, 7, 8]], 0.0)
    assert np.all(np.isfinite(d))
