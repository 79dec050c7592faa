"""pd.Batch with values a world cannot hold: bools and complex numbers, scaled parameters beyond
float32, a fractional step count: a SceneError naming the key, never a coerced value, a silent inf
or a NumPy warning."""

import warnings

import numpy as np
import pytest

import particledyn as pd


def template():
    b = pd.Builder()
    grid = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=100.0, damping=0.01)
    b.nail(grid[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("values", [[True, False], np.array([True, False]), [1.0, True],
                                    np.array([1.0 + 1.0j, 2.0])])
def test_bools_and_complex_numbers_are_not_coerced(values):
    # before: True became 1.0 and 1+1j became 1.0 (a ComplexWarning), and the batch ran
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match="vary 'stiffness_scale': values must be numbers"):
            pd.Batch(template(), worlds=2, vary={"stiffness_scale": values})


@pytest.mark.parametrize("key,values,match", [
    ("stiffness_scale", [1e39, 1.0], r"vary: the worlds' spring stiffness 1e\+41, beyond float32's range"),
    ("mass_scale", [1e-40, 1.0], r"vary 'mass_scale': a world's inverse mass 1e\+42, beyond float32's range"),
    ("gravity", [-1e39, -9.81], r"vary 'gravity' -1e\+39, beyond float32's range"),
    ("v0", np.full((2, 9, 3), 1e39),  # (particles 0-2 are nailed: velocity 0)
     r"vary 'v0' particle 3 has velocity 1e\+39, beyond float32's range"),
])
def test_values_beyond_float32_are_refused_and_fit_float64(key, values, match):
    # before: the float32 tables held inf (with a RuntimeWarning from the cast), and the batch ran
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match=match):
            pd.Batch(template(), worlds=2, vary={key: values})
    batch = pd.Batch(template(), worlds=2, vary={key: values}, precision="float64")  # which holds them
    assert batch.world_count == 2


def test_a_fractional_step_count_is_refused_as_by_system_run():
    # before: int(1.5) ran 1 step
    batch = pd.Batch(template(), worlds=2, vary={"stiffness_scale": [1.0, 2.0]})
    for steps in (1.5, True, "2"):
        with pytest.raises(pd.SceneError, match=r"run: steps must be an integer"):
            batch.run("symplectic-euler", 1e-3, steps)
    assert (batch.times() == 0.0).all()
    batch.run("symplectic-euler", 1e-3, np.int64(2))
    np.testing.assert_allclose(batch.times(), 2e-3)
