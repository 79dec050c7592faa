"""A mouse-spring cursor far beyond the watchdog's ``blowup_limit`` (1e30 m, float32 holds it). The
drag was taken; the first step pulled the particle to ~1e26 m and the blow-up's advice was "reduce
dt", though no dt could help: the cursor is where a blow-up lies. Now the cursor is refused by name
(a grab and a move alike) and nothing changes; one within the limit is held."""

import pytest

import particledyn as pd
from particledyn.sandbox import Sandbox


def fresh():
    s = Sandbox()
    s.create(0.0, 1.0)
    return s


@pytest.mark.parametrize("x,y", [(1e30, 0.0), (0.0, -1e13)])
def test_a_grab_beyond_the_blowup_limit_is_refused_by_name(x, y):
    s = fresh()
    with pytest.raises(pd.SceneError, match=r"mouse spring target -?1e\+(30|13) is beyond system\.blowup_limit = 1e\+12"):
        s.drag(0, x, y)
    assert s.state()["drag"] is None
    s.step_frame()  # a plain fall, as in a sandbox never dragged
    ref = fresh()
    ref.step_frame()
    assert s.state()["positions"] == ref.state()["positions"]


def test_a_move_beyond_the_blowup_limit_keeps_the_old_target():
    s = fresh()
    s.drag(0, 0.5, 2.0)
    with pytest.raises(pd.SceneError, match=r"beyond system\.blowup_limit"):
        s.drag(0, 1e30, 0.0)
    assert s.state()["drag"] == {"particle": 0, "target": [0.5, 2.0]}
    s.step_frame()  # no blow-up: the target is still (0.5, 2)


def test_the_mouse_force_of_the_system_refuses_too():
    s = fresh()
    mouse = next(f for f in s.system.forces if isinstance(f, pd.MouseSpring))
    with pytest.raises(pd.SceneError, match=r"beyond system\.blowup_limit"):
        mouse.grab(0, (1e30, 0.0, 0.0))


def test_a_far_cursor_within_a_raised_limit_is_held():
    s = fresh()
    s.system.blowup_limit = 1e31
    s.drag(0, 1e30, 0.0)
    assert s.state()["drag"]["target"] == [1e30, 0.0]


def test_a_cursor_within_the_limit_steps():
    s = fresh()
    s.drag(0, 1e3, 0.0)
    s.step_frame()
    x = s.state()["positions"][0][0]
    assert 0.0 < x < 1e3  # pulled toward the cursor, finite


def test_a_raised_limit_outlives_the_sandbox_s_edits():
    """(Each create or attach builds a new system: the limit went back to 1e12, and the cursor held within
    the raised one was a blow-up at the next frame, advising a smaller dt.)"""
    s = fresh()
    s.system.blowup_limit = 1e31
    s.system.watchdog_every = 3
    s.drag(0, 1e30, 0.0)
    s.create(1.0, 1.0)
    s.attach(0, 1)
    assert (s.system.blowup_limit, s.system.watchdog_every) == (1e31, 3)
    s.release()
    s.step_frame()
