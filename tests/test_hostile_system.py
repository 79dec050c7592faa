"""``system.set_state`` with the right number of values in another layout than flat [dim] or
[2n, 3]: rows [x_i, v_i] of shape (n, 6) (NumPy or Warp) are refused by shape (they used to be
read as [x_2i, x_2i+1]: positions and velocities scrambled, in silence); [2, n, 3] still reads. The
watchdog's period and the stability check take only what they mean (-1, 1.5 and "no" were kept, unchecked)."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


def three():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    return b.build(device="cpu")


@pytest.mark.parametrize("make", [lambda y: y.reshape(3, 6), lambda y: y.reshape(1, 18),
                                  lambda y: wp.array(y.reshape(3, 6), dtype=wp.float32, device="cpu")])
def test_another_layout_of_the_right_size_is_refused(make):
    system = three()
    before = system.get_state().numpy().copy()
    rows = np.concatenate([before[:9].reshape(3, 3), before[9:].reshape(3, 3) + 5.0], axis=1)  # (n, 6): [x_i, v_i]
    with pytest.raises(pd.SceneError, match=r"set_state: state has shape \(\d+, \d+\); the layout is flat "
                                            r"\[dim\] = \[18\], \[2n, 3\] = \[6, 3\] or \[2, n, 3\]"):
        system.set_state(make(rows.reshape(-1)))
    assert np.array_equal(system.get_state().numpy(), before)  # unchanged


def test_the_documented_layouts_set_positions_then_velocities():
    system = three()
    y = np.arange(18.0)
    for state in (y, y.reshape(6, 3), y.reshape(2, 3, 3), wp.array(y.reshape(6, 3), dtype=wp.vec3, device="cpu"),
                  wp.array(y.reshape(6, 3), dtype=wp.float32, device="cpu")):
        system.set_state(state)
        assert np.array_equal(system.positions(), y[:9].reshape(3, 3))
        assert np.array_equal(system.velocities(), y[9:].reshape(3, 3))


@pytest.mark.parametrize("value", [-1, 1.5, "10", True, None])
def test_a_watchdog_period_that_is_not_a_count_is_refused(value):
    system = three()
    with pytest.raises(pd.SceneError, match="watchdog_every"):
        system.watchdog_every = value
    assert system.watchdog_every == 1


@pytest.mark.parametrize("value", ["no", 0, 1, None])
def test_check_stability_takes_true_or_false_only(value):
    system = three()
    with pytest.raises(pd.SceneError, match="check_stability must be true or false"):
        system.check_stability = value
    system.check_stability = np.bool_(False)
    assert system.check_stability is False
