"""A batch world whose RK45 or DOP853 step cannot meet its tolerances (``max_steps`` internal steps
in one outer step). It was frozen holding its bank's last accepted *internal* state, part-way through
the failed step, while its clock and its report said "the world holds its last good state (step N,
t = T s)", the start of that step: positions and velocities off the solo run's (which leaves the
system at the start of the step), the report's step one later than the solo error's and no particle
(-1). Now the world holds the state at the start of the failed step (kept on the device at each outer
step's start), and ``batch.failure(i)`` has the solo error's step, time and particle."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


def solo_failure(batch, w, make, dt, steps):
    builder, _ = batch.world_builder(w)
    s = builder.build()
    with pytest.raises(pd.InstabilityError) as info:
        s.run(make(), dt, steps)
    return s, info.value


@pytest.mark.parametrize("solver,scale,max_steps,dt,steps,devices", [
    ("rk45", 50.0, 3, 1e-2, 5, None),                     # fails in its first step
    ("dop853", 50.0, 3, 1e-2, 5, ["cpu", "cpu"]),         # (world 1 is the second shard's first world)
    ("rk45", 151.99110829529332, 4, 2e-3, 4, None),       # fails in its second step, after one accepted
])
def test_a_world_that_cannot_meet_its_tolerances_holds_the_solo_state(solver, scale, max_steps, dt, steps, devices):
    def make():
        return pd.make_solver(solver, max_steps=max_steps)

    batch = pd.Batch(small_cloth(), 2, vary={"stiffness_scale": [1.0, scale]}, devices=devices)
    batch.run(make(), dt, steps)
    np.testing.assert_array_equal(batch.blown_up(), [1])
    s, alone = solo_failure(batch, 1, make, dt, steps)
    np.testing.assert_array_equal(batch.positions(1), s.positions())
    np.testing.assert_array_equal(batch.velocities(1), s.velocities())
    assert batch.times()[1] == s.time and batch.step_counts()[1] == s.step_count
    err = batch.failure(1)
    assert (err.step, err.time, err.particle) == (alone.step, alone.time, alone.particle), (str(err), str(alone))
    assert "world 1 " in str(err) and f"largest error at particle {alone.particle}" in str(err)
    # the other world went on as alone
    builder, _ = batch.world_builder(0)
    s0 = builder.build()
    s0.run(make(), dt, steps)
    np.testing.assert_array_equal(batch.positions(0), s0.positions())
