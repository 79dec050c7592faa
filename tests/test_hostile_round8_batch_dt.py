"""``batch.run(solver, dt, steps)`` with a dt that is not a number. The batch took ``float(dt)``:
``dt=True`` stepped every world by 1 s and ``dt="1e-3"`` by 1 ms (coerced, in silence), ``"abc"`` was
Python's ValueError and ``np.timedelta64(1, "ms")`` a TypeError, where ``system.run`` refuses them all
(``run: time step dt must be a number, got True``). Now the batch checks dt as the system does, before
any world steps."""

import numpy as np
import pytest

import particledyn as pd


def batch():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_force(pd.Gravity((0, -10, 0)))
    return pd.Batch(b, 2)


@pytest.mark.parametrize("dt", [True, "1e-3", "abc", np.timedelta64(1, "ms"), [1e-3]])
def test_a_dt_that_is_not_a_number_is_refused(dt):
    bt = batch()
    with pytest.raises(pd.SceneError, match=r"run: time step dt must be a number"):
        bt.run("symplectic-euler", dt, 2)
    assert bt.times().tolist() == [0.0, 0.0] and bt.step_counts().tolist() == [0, 0]


def test_numbers_still_step():
    bt = batch()
    bt.run("symplectic-euler", np.float32(0.5), 2)
    assert bt.times().tolist() == [1.0, 1.0]
