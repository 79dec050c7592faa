"""Hostile round 6: ``system.deriv_eval(state, t, out)`` / ``derivative`` with ``out`` the system's
own state array, or an array overlapping ``state``, wrote the derivative over the state, in
silence."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


def _system():
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=50.0, damping=0.01)
    b.add_force(pd.Gravity((0, -9.81, 0)))
    return b.build(device="cpu")


@pytest.mark.parametrize("method", ["deriv_eval", "derivative"])
def test_out_overlapping_the_state_is_refused(method):
    s = _system()
    y0 = s.get_state().numpy().copy()
    own = s._y
    alias = wp.array(ptr=own.ptr, dtype=own.dtype, shape=own.shape, device=own.device, copy=False)
    mine = s.get_state()
    for state, out in ((None, own), (None, alias), (mine, mine), (own.flatten(), alias)):
        with pytest.raises(pd.SceneError, match="out"):
            getattr(s, method)(state, 0.0, out)
    assert np.array_equal(s.get_state().numpy(), y0)
    assert np.array_equal(mine.numpy(), y0)
    # a separate out still works
    out = wp.zeros_like(own)
    getattr(s, method)(mine, 0.0, out)
    assert np.array_equal(out.numpy(), s.deriv_eval().numpy())
