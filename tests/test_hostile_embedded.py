"""Adaptive tolerances beyond the precision's range: refused by name (in float32 such an rtol is inf,
and inf * 0 made the error norm NaN: every step was rejected, down to 7e-18 s, and the error said to
loosen the tolerances)."""

import numpy as np
import pytest

import particledyn as pd


def system(precision):
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])  # a zero component: where inf * 0 is NaN
    b.add_spring(0, 1, 10.0)
    b.nail(0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision=precision)


@pytest.mark.parametrize("name", ["rk45", "dop853"])
@pytest.mark.parametrize("key", ["rtol", "atol"])
@pytest.mark.parametrize("path", ["run", "step"])
def test_a_tolerance_beyond_float32_is_refused_and_fits_float64(name, key, path):
    solver = pd.make_solver(name, **{key: 1e39})
    s = system("float32")
    with pytest.raises(pd.SceneError, match=rf"{name}: {key}=1e\+39 is beyond float32's range"):
        s.run(solver, 1e-3, 2) if path == "run" else solver.step(s, 1e-3)
    s = system("float64")
    s.run(solver, 1e-3, 2) if path == "run" else solver.step(s, 1e-3)
    assert np.isfinite(s.positions()).all()


def test_the_largest_float32_tolerance_runs():
    s = system("float32")
    s.run(pd.make_solver("rk45", rtol=3.0e38), 1e-3, 2)
    assert np.isfinite(s.positions()).all() and s.step_count == 2
