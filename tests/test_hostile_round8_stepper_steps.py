"""``system.stepper(solver, dt).run(steps)`` (the fast path ``system.run`` uses, public through
``system.stepper``) with a step count that is not an integer. It was ``int(steps)``: 2.7 ran 2 steps,
``True`` 1 and ``"3"`` 3, ``np.timedelta64(2)`` 2 (coerced, in silence), where ``system.run`` refuses
them (``run: steps must be an integer, got 2.7``). Now the stepper checks them as ``system.run`` does,
before any step."""

import numpy as np
import pytest

import particledyn as pd


def stepper():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_force(pd.Gravity((0, -10, 0)))
    system = b.build()
    return system, system.stepper(pd.SymplecticEuler(), 1e-3)


@pytest.mark.parametrize("steps", [2.7, True, "3", np.timedelta64(2), None])
def test_a_step_count_that_is_not_an_integer_is_refused(steps):
    system, st = stepper()
    with pytest.raises(pd.SceneError, match=r"stepper\.run: steps must be an integer"):
        st.run(steps)
    assert system.step_count == 0 and system.time == 0.0


def test_negative_counts_are_refused_and_integers_step():
    system, st = stepper()
    with pytest.raises(pd.SceneError, match=r"stepper\.run: steps must be >= 0, got -1"):
        st.run(-1)
    st.run(np.int64(3))
    assert system.step_count == 3
