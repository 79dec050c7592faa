"""Hostile round 7: ``pd.DOP853(first_step=h)`` with h at or below the smallest internal step the
adaptive loop takes (4 float64 eps of max(|t|, dt): 8.9e-19 s at dt = 1 ms; 1e-300, or 1e-320 which
float32 and float64 cannot even hold as a normal number) failed at its first internal step with
"could not meet rtol=..., atol=...: loosen the tolerances or use implicit-euler": the blame on the
tolerances, not on the step the user gave. It is now a SceneError naming first_step, its value and
the floor; a first_step above the floor runs, as None does."""

import numpy as np
import pytest

import particledyn as pd


def _cloth(precision):
    b = pd.Builder()
    grid = b.add_cloth_grid(4, 4, 0.1, stiffness=100.0)
    b.nail(grid[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision=precision)


FLOOR = 4.0 * np.finfo(np.float64).eps * 1e-3  # at t = 0, dt = 1 ms


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("first_step", [1e-320, 1e-300, 1e-30, FLOOR])
@pytest.mark.parametrize("fast", [True, False])
def test_a_first_step_at_or_below_the_floor_is_named(first_step, precision, fast):
    s = _cloth(precision)
    solver = pd.DOP853(first_step=first_step)
    with pytest.raises(pd.SceneError, match=r"^dop853: first_step = .* s is at or below the smallest internal step it "
                                            r"takes at t = 0 s with dt = 0\.001 s \(8\.88e-19 s"):
        s.run(solver, 1e-3, 2) if fast else solver.step(s, 1e-3)
    assert s.time == 0.0 and s.step_count == 0


@pytest.mark.parametrize("first_step", [2 * FLOOR, 1e-6, None])
def test_a_first_step_above_it_runs_to_the_same_state(first_step):
    s = _cloth("float64")
    s.run(pd.DOP853(first_step=first_step), 1e-3, 2)
    reference = _cloth("float64")
    reference.run(pd.DOP853(), 1e-3, 2)
    assert np.allclose(s.positions(), reference.positions(), rtol=0, atol=1e-6)  # within the tolerances
