"""A free particle that starts beyond the watchdog's limit: the blow-up at the first step says so
(a smaller dt cannot help), on both paths; a true blow-up keeps the advice about dt."""

import numpy as np
import pytest

import particledyn as pd


def scene(far: float):
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [far, 0.0, 0.0]])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision="float64")


@pytest.mark.parametrize("path", ["run", "step"])
def test_a_start_beyond_the_limit_is_named_as_such(path):
    # before: "reduce dt (see system.max_stable_dt(solver)) or use a more stable solver", at any dt
    system = scene(2.0e12)  # beyond the default limit, 1e12
    advance = (lambda: system.run(pd.SymplecticEuler(), 1e-3, 2)) if path == "run" else \
        (lambda: pd.SymplecticEuler().step(system, 1e-3))
    with pytest.raises(pd.InstabilityError) as info:
        advance()
    message = str(info.value)
    assert (info.value.step, info.value.particle) == (1, 1)
    assert "its position was already 2000000000000.0 before the step, beyond system.blowup_limit = 1e+12" in message
    assert "reduce dt" not in message
    system.blowup_limit = 1.0e13  # the advice works
    advance()
    assert np.isfinite(system.positions()).all()


@pytest.mark.parametrize("path", ["run", "step"])
def test_a_blow_up_from_within_keeps_the_dt_advice(path):
    system = scene(1.0)
    system.blowup_limit = 1.0  # particle 0 falls past 1 m/s during the run: a blow-up in the run
    advance = (lambda: system.run(pd.SymplecticEuler(), 1e-2, 50)) if path == "run" else \
        (lambda: [pd.SymplecticEuler().step(system, 1e-2) for _ in range(50)])
    with pytest.raises(pd.InstabilityError) as info:
        advance()
    assert "reduce dt" in str(info.value) and "already" not in str(info.value)


@pytest.mark.parametrize("value,match", [(float("nan"), "must be finite"), (float("inf"), "must be finite"),
                                         (0.0, "must be > 0"), (-1.0, "must be > 0"), ("1e3", "must be a number"),
                                         (True, "must be a number")])
def test_a_blowup_limit_that_is_not_a_positive_number_is_refused(value, match):
    # before: NaN made every state a blow-up; a string failed in Warp's launch (a RuntimeError)
    system = scene(1.0)
    with pytest.raises(pd.SceneError, match=f"blowup_limit {match}"):
        system.blowup_limit = value
    assert system.blowup_limit == 1.0e12
    system.blowup_limit = 1.0e3
    system.run(pd.SymplecticEuler(), 1e-3, 2)
    assert system.blowup_limit == 1.0e3
