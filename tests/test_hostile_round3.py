"""Round 3 of the hostile review: options of the public API that were coerced or kept unchecked.

``pd.RK45`` / ``pd.DOP853``: ``adaptive="no"`` is truthy (the solver adapted, in silence) and
``max_steps`` went through ``int()`` (1.5 ran as 1, ``True`` as 1, ``"abc"`` a ValueError)."""

import pytest

import particledyn as pd
from hostile import small_cloth


@pytest.mark.parametrize("cls", [pd.RK45, pd.DOP853])
@pytest.mark.parametrize("value", ["no", "false", 0, 1, None])
def test_adaptive_takes_true_or_false_only(cls, value):
    with pytest.raises(pd.SceneError, match=rf"{cls.name}: adaptive must be true or false, got {value!r}"):
        cls(adaptive=value)
    with pytest.raises(pd.SceneError, match="adaptive must be true or false"):
        pd.make_solver(cls.name, adaptive=value)


@pytest.mark.parametrize("cls", [pd.RK45, pd.DOP853])
@pytest.mark.parametrize("value", [1.5, True, "100", None, 0, -3])
def test_max_steps_takes_a_count_only(cls, value):
    with pytest.raises(pd.SceneError, match=rf"{cls.name}: max_steps must be"):
        cls(max_steps=value)


@pytest.mark.parametrize("cls", [pd.RK45, pd.DOP853])
def test_a_fixed_step_solver_still_takes_one_step_of_dt(cls):
    system = small_cloth().build(device="cpu", precision="float64")
    solver = cls(adaptive=False, max_steps=7)
    assert not solver.adaptive and solver.max_steps == 7
    solver.step(system, 1e-3)
    assert solver.accepted_steps == 1 and system.time == 1e-3  # one internal step of dt, no control
