"""Hostile round 5: a refused ``batch.set`` of a key not varied at build left the key in
``batch.vary``, so ``max_stable_dt`` and ``world_builder`` used values the worlds never ran with
(a mass_scale of 100 gave a 10x larger "stable" step, in silence)."""

import numpy as np
import pytest

import particledyn as pd


def _builder():
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=50.0, damping=0.01)
    b.nail(g[0])
    b.add_force(pd.Gravity((0, -9.81, 0)))
    b.add_force(pd.Drag(0.01))
    return b


@pytest.mark.parametrize("devices", [None, ["cpu", "cpu"]])
def test_a_refused_set_changes_nothing(devices):
    batch = pd.Batch(_builder(), 4, vary={"drag": np.full(4, 0.01)}, devices=devices)
    dt0 = batch.max_stable_dt("symplectic-euler")
    m0 = batch.world_builder(1)[0].build().masses
    with pytest.raises(pd.SceneError, match="built without varying 'mass_scale'"):
        batch.set("mass_scale", np.full(4, 100.0))
    assert set(batch.vary) == {"drag"}
    assert np.array_equal(batch.max_stable_dt("symplectic-euler"), dt0)
    assert np.array_equal(batch.world_builder(1)[0].build().masses, m0)
    # the template's own bound: the worlds run its masses
    alone = _builder().build().max_stable_dt(pd.SymplecticEuler())
    np.testing.assert_allclose(dt0, alone, rtol=1e-12)
