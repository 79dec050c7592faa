"""Hostile round 5: ``system.run(solver, 1e38, 10)`` in float32 took the clock to 1e39 s, beyond
float32's range: every later kernel saw t = inf (forces and colliders of t NaN), and the sandbox's
next edit failed on the clock it could not set back."""

import numpy as np
import pytest

import particledyn as pd


def _system(precision):
    b = pd.Builder()
    b.add_particles(np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1))  # at rest, no forces: stays put
    return b.build(device="cpu", precision=precision)


def test_a_run_past_float32s_clock_is_refused_before_any_step():
    s = _system("float32")
    x0 = s.get_state().numpy()
    with pytest.raises(pd.SceneError, match=r"run: 10 steps of 1e\+38 s from t = 0 s end at t = 1e\+39 s, beyond float32"):
        s.run(pd.SymplecticEuler(), 1e38, 10)
    assert s.time == 0.0 and s.step_count == 0
    assert np.array_equal(s.get_state().numpy(), x0)
    s.run(pd.SymplecticEuler(), 1e38, 3)  # ends at 3e38: inside the range
    assert s.time == pytest.approx(3e38) and s.step_count == 3


def test_float64_runs_it():
    s = _system("float64")
    s.run(pd.SymplecticEuler(), 1e38, 10)
    assert s.time == pytest.approx(1e39) and s.step_count == 10
