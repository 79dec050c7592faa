"""Hostile round 5: ``system.time = 1e39`` in float32 was kept; every kernel then saw t = inf, a
force of t was NaN (``deriv_eval`` in silence) and the run's blow-up was blamed on dt."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def pulse(x: wp.vec3, v: wp.vec3, t: float):
    return wp.vec3(wp.sin(t), 0.0, 0.0)


def _system(precision):
    b = pd.Builder()
    b.add_particles(np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1))
    b.add_force(pd.Field(pulse))
    return b.build(device="cpu", precision=precision)


def test_a_clock_beyond_float32_is_refused_and_kept():
    s = _system("float32")
    s.time = 2.0
    with pytest.raises(pd.SceneError, match=r"time 1e\+39, beyond float32's range"):
        s.time = 1e39
    assert s.time == 2.0
    assert np.isfinite(s.deriv_eval().numpy()).all()


def test_float64_keeps_such_a_clock():
    s = _system("float64")
    s.time = 1e39
    assert s.time == 1e39
