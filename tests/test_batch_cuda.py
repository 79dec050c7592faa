"""pd.Batch on cuda:0: world i of a batch equals the same world run alone on cuda:0, bit for bit, for
every batched solver in both precisions (the oracle: the solo fast path on the same device).
Skipped where no CUDA device is present (``pytest -m cuda`` runs only the CUDA tests). Small worlds
and few steps: what it costs is compilation."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")]

W = 2
DEVICE = "cuda:0"
# (solver, dt [s], runs): a 64-step graph and single steps for the fixed-step solvers
CASES = [("symplectic-euler", 1e-3, (66,)), ("verlet", 1e-3, (66,)), ("euler", 2e-4, (66,)),
         ("midpoint", 1e-3, (66,)), ("rk4", 1e-3, (66,)), ("implicit-euler", 5e-3, (66,)),
         ("rk45", 5e-3, (3, 2)), ("dop853", 5e-3, (3, 2))]


def cloth() -> pd.Builder:
    b = pd.Builder()
    g = b.add_cloth_grid(4, 3, 0.1, mass=0.01, stiffness=200.0, damping=0.05, bend_stiffness=50.0)
    b.nail(g[0, 0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("solver, dt, runs", CASES)
def test_cuda_world_equals_the_solo_run(solver, dt, runs, precision):
    vary = {"stiffness_scale": np.array([0.5, 2.0]), "mass_scale": np.array([1.0, 1.5])}
    batch = pd.Batch(cloth(), W, vary, device=DEVICE, precision=precision)
    for steps in runs:
        batch.run(solver, dt, steps)
    assert batch.blown_up().size == 0
    for i in range(W):
        b, _ = batch.world_builder(i)
        s = b.build(device=DEVICE, precision=precision)
        s.check_stability = False
        method = pd.make_solver(solver)
        for steps in runs:
            s.run(method, dt, steps)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
        assert batch.times()[i] == s.time
    assert not np.array_equal(batch.positions(0), batch.positions(1))
