"""``pd.Batch`` given something other than a builder (None, the system a builder built) is a
SceneError naming it, and ``batch.reset([])`` resets no world (they used to be an AttributeError
and NumPy's IndexError: ``[]`` is a float array)."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth as cloth



@pytest.mark.parametrize("make,match", [
    (lambda: None, r"Batch: builder must be a pd.Builder, got None"),
    (lambda: cloth().build(device="cpu"), r"Batch: builder must be a pd.Builder \(pass the scene's pd.Builder, "
                                          r"not the system it built\), got ParticleSystem"),
])
def test_a_batch_of_something_other_than_a_builder_is_refused(make, match):
    with pytest.raises(pd.SceneError, match=match):
        pd.Batch(make(), 2, device="cpu")


def test_resetting_no_world_leaves_every_world_as_it_is():
    batch = pd.Batch(cloth(), 2, {"stiffness_scale": [1.0, 2.0]}, device="cpu")
    batch.run("symplectic-euler", 1e-3, 3)
    before = [batch.positions(w) for w in range(2)]
    batch.reset([])
    batch.reset(np.array([], dtype=np.int64))
    assert all(np.array_equal(batch.positions(w), before[w]) for w in range(2))
    assert list(batch.step_counts()) == [3, 3]
    batch.reset([1])  # (the oracle that reset does reset: world 1 back at its start, world 0 not)
    assert list(batch.step_counts()) == [3, 0]
    assert np.array_equal(batch.positions(1), cloth().build(device="cpu").positions())
