"""``batch.run(pd.DOP853(first_step=h0), ...)`` with h0 at or below the smallest internal step a world takes
(4 float64 eps of max(|t|, dt)). Alone, the solver refuses it before the first step, naming first_step
(tests/test_hostile_round7_first_step.py); the batch took it: at 1e-300 s every world was frozen with
"could not meet rtol=..., atol=...", blaming the tolerances, and at 1e-18 s the worlds ran where alone they
are refused. Now the batch refuses it as the solo solver does, naming the world, before any world steps
(every shard checked first)."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


@pytest.mark.parametrize("devices", [None, ["cpu", "cpu"]])
def test_a_first_step_below_the_floor_is_refused_as_alone(devices):
    batch = pd.Batch(small_cloth(), 2, vary={"dt": [1e-2, 1e3]}, devices=devices)
    solver = pd.DOP853(first_step=1e-15)  # above world 0's floor (8.9e-18 s), below world 1's (8.9e-13 s)
    with pytest.raises(pd.SceneError) as info:
        batch.run(solver, None, 2)
    builder, dt = batch.world_builder(1)
    with pytest.raises(pd.SceneError) as alone:
        builder.build().run(pd.DOP853(first_step=1e-15), dt, 2)
    assert str(info.value) == f"world 1: {alone.value}"
    assert batch.times().tolist() == [0.0, 0.0] and batch.step_counts().tolist() == [0, 0]
    assert batch.blown_up().size == 0


def test_a_first_step_above_the_floor_runs_as_alone():
    batch = pd.Batch(small_cloth(), 2, vary={"dt": [1e-2, 2e-2]})
    batch.run(pd.DOP853(first_step=1e-6), None, 2)
    for w in range(2):
        builder, dt = batch.world_builder(w)
        s = builder.build()
        s.run(pd.DOP853(first_step=1e-6), dt, 2)
        np.testing.assert_array_equal(batch.positions(w), s.positions())
