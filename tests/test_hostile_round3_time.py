"""``system.time``, the simulated time [s] of the public contract, set to NaN, inf or a string: it was kept
unchecked, and every later step advanced a NaN clock (positions finite, the time NaN, in silence). Now it
takes a finite number only, as ``blowup_limit`` and ``watchdog_every`` are checked where they are set."""

import math

import pytest

import particledyn as pd
from hostile import small_cloth


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "5", None, True])
def test_a_time_that_is_not_a_finite_number_is_refused(value):
    system = small_cloth().build(device="cpu")
    system.run(pd.Verlet(), 1e-3, 2)
    with pytest.raises(pd.SceneError, match=r"^time must be"):
        system.time = value
    assert system.time == 2e-3  # unchanged
    system.run(pd.Verlet(), 1e-3, 2)
    assert math.isfinite(system.time)


@pytest.mark.parametrize("step", ["fast", "reference"])
def test_a_time_set_between_runs_is_where_the_clock_goes_on(step):
    system = small_cloth().build(device="cpu", precision="float64")
    system.time = 5  # an int is a number
    if step == "fast":
        system.run(pd.Verlet(), 2.0**-10, 2)
    else:
        pd.Verlet().step(system, 2.0**-10)
        pd.Verlet().step(system, 2.0**-10)
    assert system.time == 5 + 2.0**-9 and system.step_count == 2  # (exact in binary)
