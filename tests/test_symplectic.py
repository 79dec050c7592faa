"""The symplectic solvers (particledyn/solvers/symplectic.py: symplectic Euler, velocity Verlet): the
invariant that only they keep. Their order, nails and linear momentum are held with the other
fixed-step solvers in tests/test_solvers.py."""

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.parametrize("name", ["symplectic-euler", "verlet"])
def test_central_forces_conserve_angular_momentum(name):
    rng = np.random.default_rng(8)
    b = pd.Builder()
    n, m = 20, 60
    b.add_particles(rng.uniform(-1, 1, (n, 3)), rng.normal(0, 0.5, (n, 3)), rng.uniform(0.5, 2, n))
    a = rng.integers(0, n, m)
    b.add_springs(a, (a + rng.integers(1, n, m)) % n, rng.uniform(5, 20, m), 0.0, rng.uniform(0.2, 1.0, m))
    system = b.build(precision="float64")

    def angular():
        return (system.masses[:, None] * np.cross(system.positions(), system.velocities())).sum(0)

    L0 = angular()
    solver = pd.make_solver(name)
    for _ in range(200):
        solver.step(system, 2e-3)
    np.testing.assert_allclose(angular(), L0, atol=1e-11)
