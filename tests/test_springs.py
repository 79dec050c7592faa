"""Damped springs (particledyn/forces/springs.py): the force law against the NumPy oracle through
deriv_eval, and a hanging chain's static stretch against its closed form. The fast path's spring walks
are held to the reference in tests/test_fastpath.py and tests/test_fastpath_scatter.py."""

import numpy as np
import pytest

import particledyn as pd
from reference import build_network


TOL = {"float32": dict(rtol=2e-4, atol=2e-4), "float64": dict(rtol=1e-11, atol=1e-11)}


def test_deriv_eval_matches_numpy(device, precision):
    """Oracle: reference.spring_forces with gravity and linear drag, in NumPy, on a random nailed network."""
    rng = np.random.default_rng(1)
    system, expected = build_network(rng, device, precision)
    got = system.deriv_eval().numpy()
    assert got.shape == (system.dim,)
    np.testing.assert_allclose(got, expected, **TOL[precision])


@pytest.mark.parametrize("name", ["symplectic-euler", "rk4"])
def test_hanging_chain_static_stretch(name):
    """Oracle: the closed-form static stretch of each spring of a hanging chain, (masses below) m g / k."""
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
    # 5 s at dt = 5 ms (0.38 of symplectic Euler's limit): both methods' fixed point is the static
    # balance f(x) = 0, v = 0 at any stable dt, and drag takes the motion's amplitude by e^-25 in 5 s
    for _ in range(1000):
        solver.step(system, 5e-3)
    y = system.positions()[chain, 1]
    stretch = (y[:-1] - y[1:]) - r  # spring j from the top carries N - j masses
    expected = np.arange(N, 0, -1) * m * g / k
    np.testing.assert_allclose(stretch, expected, rtol=1e-6, atol=1e-9)
    assert -y[-1] == pytest.approx(N * r + m * g * N * (N + 1) / (2 * k), rel=1e-7)
    assert np.abs(system.velocities()).max() < 1e-6
