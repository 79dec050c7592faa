"""A batch of a scene whose particles are all nailed, stepped by RK45 or DOP853. The adaptive batch
stopped at once where nothing moves: its worlds' clocks stayed at time 0 and step 0 after any number
of steps (a sweep's table said ``steps = 0, time = 0``), where the same world alone (and every other
batched solver) advances its clock by dt a step. Now the clocks run, as alone."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


def all_nailed():
    b = small_cloth()
    b.nail(np.arange(9))
    return b


@pytest.mark.parametrize("solver", ["rk45", "dop853"])
def test_the_clocks_of_an_all_nailed_adaptive_batch_run_as_alone(solver):
    batch = pd.Batch(all_nailed(), 2, vary={"dt": [1e-2, 3e-3]})
    batch.run(solver, None, 5)
    batch.run(solver, None, 2)
    for w in range(2):
        builder, dt = batch.world_builder(w)
        s = builder.build()
        s.run(pd.make_solver(solver), dt, 5)
        s.run(pd.make_solver(solver), dt, 2)
        assert batch.times()[w] == s.time and batch.step_counts()[w] == s.step_count == 7
        np.testing.assert_array_equal(batch.positions(w), s.positions())
    assert batch.internal_steps().tolist() == [[0, 0], [0, 0]] and len(batch.blown_up()) == 0
