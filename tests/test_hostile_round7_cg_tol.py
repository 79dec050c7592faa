"""Hostile round 7: ``pd.ImplicitEuler(tol=1e-30)`` (or ``pd.BDF2``) in float32: a relative residual
below the precision's machine epsilon, which the conjugate gradients' float32 arithmetic cannot
reach. Every step ran to max_iter, and the ConvergenceError advised "raise max_iter, loosen tol or
reduce dt" (the residual stalled at 7e-8, float32's level). Such a tol is now a SceneError before the
first step naming tol, the precision and its epsilon; float64 takes it down to its own epsilon."""

import numpy as np
import pytest

import particledyn as pd


def _cloth():
    b = pd.Builder()
    grid = b.add_cloth_grid(8, 8, 0.05, stiffness=5000.0)
    b.nail(grid[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("solver", [pd.ImplicitEuler, pd.BDF2])
@pytest.mark.parametrize("fast", [True, False])
def test_a_tol_below_float32s_epsilon_is_refused_by_name(solver, fast):
    s = _cloth().build(precision="float32")
    stepper = solver(tol=1e-30, max_iter=50)
    with pytest.raises(pd.SceneError, match=r"^(implicit-euler|bdf2): tol = 1e-30 is below float32's machine epsilon "
                                            r"\(1\.19e-07\): a relative residual its arithmetic cannot reach"):
        s.run(stepper, 1e-2, 2) if fast else stepper.step(s, 1e-2)
    assert s.step_count == 0


def test_a_batch_refuses_it_too():
    batch = pd.Batch(_cloth(), 2)
    with pytest.raises(pd.SceneError, match="tol = 1e-30 is below float32's machine epsilon"):
        batch.run(pd.ImplicitEuler(tol=1e-30), 1e-2, 1)


def test_float64_takes_a_tol_float32_cannot_and_float32_its_epsilon():
    s = _cloth().build(precision="float64")
    s.run(pd.ImplicitEuler(tol=1e-12), 1e-2, 2)
    assert np.isfinite(s.positions()).all()
    with pytest.raises(pd.SceneError, match="below float64's machine epsilon"):
        s.run(pd.ImplicitEuler(tol=1e-17), 1e-2, 1)
    s = _cloth().build(precision="float32")
    s.run(pd.ImplicitEuler(tol=float(np.finfo(np.float32).eps)), 1e-2, 1)  # at the epsilon: taken
