"""The particle system (particledyn/system.py): deriv_eval at a given state, nailed rows, and Witkin's
solver interface. Each force's law is held through deriv_eval in the force's own file (tests/test_springs.py,
tests/test_fields.py, ...)."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from reference import build_network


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


def test_nailed_particle_derivative_is_zero_even_under_a_singular_force():
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    b.add_particle((1, 0, 0))
    b.nail(0)
    b.add_force(pd.Attractor((0, 0, 0), 1.0, softening=0.0))  # infinite at particle 0
    d = b.build().deriv_eval().numpy()
    np.testing.assert_array_equal(d[[0, 1, 2, 6, 7, 8]], 0.0)
    assert np.all(np.isfinite(d))
