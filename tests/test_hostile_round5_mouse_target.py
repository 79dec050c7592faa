"""Hostile round 5: a mouse-spring target beyond the precision's range (1e39 is inf in float32)."""

import pytest

import particledyn as pd
from particledyn.sandbox import Sandbox


def test_drag_beyond_float32_is_refused_and_changes_nothing():
    s = Sandbox()
    s.create(0.0, 1.0)
    with pytest.raises(pd.SceneError, match=r"mouse spring target 1e\+39, beyond float32's range"):
        s.drag(0, 1e39, 0.0)
    assert s.state()["drag"] is None  # nothing grabbed
    s.step_frame()  # a plain fall, as in a sandbox never dragged
    ref = Sandbox()
    ref.create(0.0, 1.0)
    ref.step_frame()
    assert s.state()["positions"] == ref.state()["positions"]


def test_moving_the_cursor_beyond_float32_keeps_the_old_target():
    s = Sandbox()
    s.create(0.0, 1.0)
    s.drag(0, 0.5, 2.0)
    with pytest.raises(pd.SceneError, match="mouse spring target"):
        s.drag(0, 0.0, -1e39)
    assert s.state()["drag"] == {"particle": 0, "target": [0.5, 2.0]}


def test_float64_holds_the_same_target():
    s = Sandbox(precision="float64")
    s.create(0.0, 1.0)
    s.system.blowup_limit = 1e40  # (within the watchdog's limit: tests/test_hostile_round9_mouse_far.py)
    s.drag(0, 1e39, 0.0)
    assert s.state()["drag"]["target"] == [1e39, 0.0]
