"""Gravity (particledyn/forces/gravity.py): a cloth in free fall keeps its shape and falls g t^2 / 2."""

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.parametrize("name", ["rk4", "verlet", "symplectic-euler"])
def test_cloth_in_free_fall_does_not_deform(name):
    """Oracle: every pairwise distance unchanged (uniform gravity strains nothing) and the mean fall g t^2 / 2."""
    b = pd.Builder()
    b.add_cloth_grid(5, 5, 0.1, origin=(0, 2, 0), mass=0.01, stiffness=100.0, damping=0.1)
    b.add_force(pd.Gravity())
    system = b.build(precision="float64")
    x0 = system.positions()
    solver = pd.make_solver(name)
    for _ in range(100):
        solver.step(system, 1e-3)
    x = system.positions()
    d0 = np.linalg.norm(x0[:, None] - x0[None], axis=2)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.testing.assert_allclose(d, d0, atol=1e-12)
    assert x[:, 1].mean() == pytest.approx(2.0 - 0.5 * 9.81 * 0.1**2, abs=1e-3)
