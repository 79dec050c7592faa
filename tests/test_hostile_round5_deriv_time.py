"""Hostile round 5: ``deriv_eval(t=...)`` / ``derivative(t=...)`` took a NaN, an infinity or 1e39 in
float32 (every time-dependent force NaN, in silence) and "1.0" (Warp's RuntimeError, or coerced)."""

import math

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def pulse(x: wp.vec3, v: wp.vec3, t: float):
    return wp.vec3(wp.sin(t), 0.0, 0.0)


def _system(precision="float32"):
    b = pd.Builder()
    b.add_particles(np.zeros((2, 3)), np.zeros((2, 3)), np.full(2, 2.0))
    b.add_force(pd.Field(pulse))
    return b.build(device="cpu", precision=precision)


@pytest.mark.parametrize("method", ["deriv_eval", "derivative"])
@pytest.mark.parametrize("t, words", [(math.nan, "must be finite"), (math.inf, "must be finite"),
                                      (1e39, "beyond float32's range"), ("1.0", "must be a number"),
                                      (True, "True")])
def test_a_bad_time_is_refused(method, t, words):
    with pytest.raises(pd.SceneError, match=f"{method}: t.*{words}"):
        getattr(_system(), method)(t=t)


@pytest.mark.parametrize("method", ["deriv_eval", "derivative"])
def test_good_times_give_the_field(method):
    s = _system()
    for t in (2, 2.0, np.float64(2.0)):
        a = getattr(s, method)(t=t).numpy().reshape(2, 2, 3)[1]
        np.testing.assert_allclose(a, [[math.sin(2.0) / 2.0, 0, 0]] * 2, rtol=1e-6)  # f / m
    s64 = _system("float64")
    a = getattr(s64, method)(t=2.0).numpy().reshape(2, 2, 3)[1]
    np.testing.assert_allclose(a, [[math.sin(2.0) / 2.0, 0, 0]] * 2, rtol=1e-6)
