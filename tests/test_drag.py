"""Linear drag (particledyn/forces/drag.py): a projectile under gravity and drag against its closed form."""

import numpy as np

import particledyn as pd
import reference as ref


def test_projectile_with_linear_drag(device, precision):
    """Oracle: the closed-form projectile under gravity and linear drag (reference.projectile_with_drag)."""
    m, kdrag = 2.0, 0.8
    g = np.array([0.0, -9.81, 0.0])
    x0, v0 = np.array([0.0, 1.0, 0.0]), np.array([5.0, 8.0, -1.0])
    b = pd.Builder()
    b.add_particle(x0, v0, m)
    b.add_force(pd.Gravity(g))
    b.add_force(pd.Drag(kdrag))
    system = b.build(device=device, precision=precision)
    solver = pd.RK4()
    for _ in range(200):
        solver.step(system, 0.01)
    x, v = ref.projectile_with_drag(x0, v0, g, kdrag / m, 2.0)
    tol = 1e-5 if precision == "float32" else 1e-10
    np.testing.assert_allclose(system.positions()[0], x, rtol=tol, atol=tol)
    np.testing.assert_allclose(system.velocities()[0], v, rtol=tol, atol=tol)
