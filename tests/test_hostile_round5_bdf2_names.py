"""Hostile round 5: BDF2's refusals and failures named implicit-euler (its base class), not bdf2."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenes.stiff import stiff_cloth


@pytest.mark.parametrize("options, words", [
    ({"tol": 0}, "tol must be in"),
    ({"max_iter": 0}, "max_iter must be"),
    ({"check_every": 0}, "check_every must be"),
    ({"refresh_every": 0}, "refresh_every must be"),
    ({"preconditioner": "mg"}, "preconditioner must be one of"),
])
def test_bdf2_options_are_refused_in_its_own_name(options, words):
    with pytest.raises(pd.SceneError, match=f"^bdf2: {words}"):
        pd.BDF2(**options)
    with pytest.raises(pd.SceneError, match=f"^implicit-euler: {words}"):
        pd.ImplicitEuler(**options)


def test_a_bdf2_solve_that_does_not_converge_names_bdf2():
    system = stiff_cloth(size=6).build(device="cpu", precision="float64")
    x0 = system.positions()
    with pytest.raises(pd.ConvergenceError, match="^bdf2: conjugate gradients did not converge at step 0"):
        pd.BDF2(tol=1e-12, max_iter=1).step(system, 1e-2)
    np.testing.assert_array_equal(system.positions(), x0)  # the step was not taken
