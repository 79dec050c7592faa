"""``batch.max_stable_dt(solver)`` of a world whose varied scales set some springs' stiffness and
damping to 0 (``stiffness_scale.bend = 0`` and ``damping_scale.bend = 0``). The batch took the
springs elastic by the template's stiffness, so those springs' kd / ks was 0 / 0 = NaN, the world's
least damping ratio NaN, read as 0 (undamped): explicit Euler's limit came out 0 ("no stable step")
and midpoint's 7.7e-7 s, where the same world built alone (``batch.world_builder(i)``) gives 2.5 ms,
with NumPy's "invalid value encountered in divide" on the way. Now a world's elastic springs are
those of its own scaled stiffness, as the solo bound takes them."""

import warnings

import numpy as np
import pytest

import particledyn as pd


def cloth():
    b = pd.Builder()
    g = b.add_cloth_grid(4, 4, 0.1, mass=0.01, stiffness=100.0, damping=0.5)
    b.nail(g[0])
    return b


@pytest.mark.parametrize("solver", ["euler", "midpoint", "symplectic-euler", "verlet", "rk4"])
def test_a_world_with_springs_scaled_to_zero_has_the_solo_stability_limit(solver):
    bt = pd.Batch(cloth(), 3, vary={"stiffness_scale.bend": [1.0, 0.0, 0.0], "damping_scale.bend": [1.0, 0.0, 2.0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NumPy division warning either
        got = bt.max_stable_dt(solver)
    solo = [bt.world_builder(w)[0].build(precision="float64").max_stable_dt(pd.make_solver(solver)) for w in range(3)]
    assert np.all(got > 0)
    np.testing.assert_allclose(got, solo, rtol=1e-12)


def test_every_spring_scaled_to_zero_is_an_undamped_limit_as_alone():
    bt = pd.Batch(cloth(), 2, vary={"stiffness_scale": [1.0, 0.0], "damping_scale": [1.0, 0.0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = bt.max_stable_dt("verlet")
    solo = [bt.world_builder(w)[0].build(precision="float64").max_stable_dt(pd.Verlet()) for w in range(2)]
    np.testing.assert_allclose(got, solo, rtol=1e-12)
