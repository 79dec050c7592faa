"""Another solver as the oracle: NVIDIA Newton's SolverSemiImplicit on the same spring cloth.

Newton evaluates the same damped-spring law and integrates with the same semi-implicit Euler, so
pd.SymplecticEuler must agree with it: bit for bit on the CPU (both sum in a fixed order there),
to float32 rounding on CUDA (Newton accumulates with atomics).
"""

import importlib.util

import numpy as np
import pytest

import particledyn as pd
from particledyn.bench import newton_peer

# Newton is imported by the tests that run (newton_peer), not when the file is collected (seconds in
# every worker process)
pytestmark = pytest.mark.skipif(importlib.util.find_spec("newton") is None, reason="newton is not installed")


def test_symplectic_euler_matches_newton_semi_implicit(device):
    b = pd.Builder()
    grid = b.add_cloth_grid(8, 8, 0.05, origin=(0, 1, 0), mass=0.01, stiffness=300.0, damping=0.05, plane="xy")
    b.nail(grid[-1])
    b.add_force(pd.Gravity((0, -9.81, 0)))
    system = b.build(device=device)
    model, solver = newton_peer(system, device)
    s0, s1 = model.state(), model.state()
    ours = pd.SymplecticEuler()
    x0 = system.positions()
    for _ in range(150):
        ours.step(system, 5e-4)
        s0.clear_forces()
        solver.step(s0, s1, None, None, 5e-4)
        s0, s1 = s1, s0
    theirs = s0.particle_q.numpy()
    assert np.abs(system.positions() - x0).max() > 5e-5  # it moved
    # float32 rounding: positions ~1 m, 150 steps; the two differ only in the order of operations
    np.testing.assert_allclose(system.positions(), theirs, rtol=0, atol=2e-6)
