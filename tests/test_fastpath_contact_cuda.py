"""Self-contact in CUDA graphs: a captured graph of a self-contact scene instantiates and replays.

Oracle: the same scene stepped with eager launches (``graph_steps = 0``: the neighbour lists
rebuilt on the drift check) on the same device, which the graph replays (the same check, the
rebuild in a conditional node) must match bit for bit (any valid list holds the same pairs within
the thickness, summed in fixed point); and the reference path (``solver.step``, Warp's hash grid)
to float32 rounding. Skipped where no CUDA device is present.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import particledyn as pd

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")]

H, K, SPACING, DT = 0.04, 800.0, 0.05, 1e-3
GRAPH_STEPS = 16


def two_patches(device: str, nx: int = 5) -> tuple[pd.ParticleSystem, np.ndarray, np.ndarray]:
    """Patch A nailed flat at y = 0; patch B above it (offset by half a cell), falling on it."""
    b = pd.Builder()
    a = b.add_cloth_grid(nx, nx, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    top = b.add_cloth_grid(nx, nx, SPACING, origin=(0.02, 0.06, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.self_contact(H, stiffness=K, damping=0.05)
    return b.build(device=device), a.reshape(-1), top.reshape(-1)


def state(system: pd.ParticleSystem) -> np.ndarray:
    return np.concatenate([system.positions(), system.velocities()])


def test_self_contact_graph_replays_match_eager_launches_and_the_reference():
    steps = 2 * GRAPH_STEPS  # two graph replays
    solver = pd.SymplecticEuler()
    graphed, a, top = two_patches("cuda:0")
    stepper = graphed.stepper(solver, DT)
    stepper.graph_steps = GRAPH_STEPS
    assert stepper.capturable
    graphed.run(solver, DT, 60)  # fall until touching: 60 steps = graphs after the first eager step
    # another scene's grid built on the host between captures and replays (its descriptor in Warp's
    # static copy source): the replays must still use this scene's own grid
    other, _, _ = two_patches("cuda:0", nx=7)
    other_solver = pd.SymplecticEuler()
    other.stepper(other_solver, DT).graph_steps = 0
    other.run(other_solver, DT, 3)
    graphed.run(solver, DT, steps)

    eager_solver = pd.SymplecticEuler()
    eager, _, _ = two_patches("cuda:0")
    eager.stepper(eager_solver, DT).graph_steps = 0
    eager.run(eager_solver, DT, 60 + steps)

    ref, _, _ = two_patches("cuda:0")
    for _ in range(60 + steps):
        solver.step(ref, DT)

    assert np.isfinite(state(graphed)).all()
    x = graphed.positions().astype(np.float64)
    gap = np.linalg.norm(x[a][:, None, :] - x[top][None, :, :], axis=2).min()
    assert gap < 1.5 * H  # they touched: contact forces were in play during the replays
    np.testing.assert_array_equal(state(graphed), state(eager))
    assert np.abs(graphed.positions() - ref.positions()).max() < 1e-4
