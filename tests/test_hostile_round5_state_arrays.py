"""Hostile round 5: get_state(out=...), deriv_eval and derivative with odd arrays.

A strided Warp slice was read (and, as ``out``, written) through its pointer as if contiguous:
the derivative of other memory, in silence. A NumPy array was an AttributeError; an ``out`` of the
wrong length or dtype a RuntimeError from Warp, or (longer) filled only in part.
"""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


def _system():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.zeros((2, 3)), np.ones(2))
    b.add_springs([0], [1], [10.0], [0.0], [0.5])  # stretched by 0.5 m: 5 N on each
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(device="cpu")


# Hooke's law by hand: [v, f/m] with v = 0.
ORACLE = np.array([0, 0, 0, 0, 0, 0, 5.0, -9.81, 0, -5.0, -9.81, 0])


@pytest.mark.parametrize("method", ["deriv_eval", "derivative"])
def test_a_strided_state_is_refused_and_a_copy_is_right(method):
    s = _system()
    y = s.get_state().numpy()
    strided = wp.array(np.repeat(y, 2), dtype=wp.float32, device="cpu")[::2]
    assert np.array_equal(strided.numpy(), y)
    with pytest.raises(pd.SceneError, match=f"{method}: state: the array is not contiguous"):
        getattr(s, method)(strided)
    with pytest.raises(pd.SceneError, match=f"{method}: out: the array is not contiguous"):
        getattr(s, method)(out=wp.zeros(2 * s.dim, dtype=wp.float32, device="cpu")[::2])
    out = getattr(s, method)(wp.clone(strided))
    np.testing.assert_allclose(out.numpy(), ORACLE, rtol=1e-6)


def test_deriv_eval_of_a_numpy_array_is_a_scene_error():
    s = _system()
    with pytest.raises(pd.SceneError, match="deriv_eval: state: expected a Warp array"):
        s.deriv_eval(s.get_state().numpy())


@pytest.mark.parametrize("out, words", [
    (lambda: wp.zeros(3, dtype=wp.float32, device="cpu"), r"float32\[3\]"),
    (lambda: wp.zeros(30, dtype=wp.float32, device="cpu"), r"float32\[30\]"),
    (lambda: wp.zeros(12, dtype=wp.float64, device="cpu"), r"float64\[12\]"),
    (lambda: np.zeros(12, dtype=np.float32), "expected a Warp array"),
    (lambda: wp.zeros(24, dtype=wp.float32, device="cpu")[::2], "not contiguous"),
])
def test_get_state_out_must_be_a_contiguous_state(out, words):
    s = _system()
    o = out()
    before = o.numpy().copy() if isinstance(o, wp.array) else o.copy()
    with pytest.raises(pd.SceneError, match="get_state: out: .*" + words):
        s.get_state(out=o)
    after = o.numpy() if isinstance(o, wp.array) else o
    assert np.array_equal(after, before)  # nothing written
    good = wp.zeros(s.dim, dtype=wp.float32, device="cpu")
    assert np.array_equal(s.get_state(out=good).numpy(), s.get_state().numpy())
