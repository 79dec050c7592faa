"""``pd.DOP853(first_step=...)`` given a bool or a string. The check was
``math.isfinite(float(first_step))``: ``True`` was taken as a first step of 1 s and ``"1e-3"`` as
1 ms (coerced, in silence), and ``"abc"`` was Python's ValueError from ``float()``. Now it is checked as
the other solver options are: a number, finite and > 0, or None."""

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.parametrize("value,match", [(True, "must be a number, got True"), ("1e-3", "must be a number, got '1e-3'"),
                                         ("abc", "must be a number, got 'abc'"), (0.0, "must be > 0"),
                                         (float("nan"), "must be finite")])
def test_first_step_must_be_a_positive_number(value, match):
    with pytest.raises(pd.SceneError, match=rf"dop853: first_step {match}"):
        pd.DOP853(first_step=value)


def test_numbers_pass():
    assert pd.DOP853(first_step=np.float32(0.5)).first_step == 0.5
    assert pd.DOP853(first_step=1).first_step == 1.0
    assert pd.DOP853().first_step is None
