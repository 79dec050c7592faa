"""``batch.world_builder(i)`` of a batch whose scene holds a user ``pd.Field(fn)``: the batch ran, but
its worlds could not be built alone (``copy.deepcopy`` of the builder reached the field's ``@wp.func``:
TypeError "cannot pickle 'getset_descriptor' object", an internal error). Now a force, like a shape,
is copied sharing its Warp function, and world i built alone gives the batch's bits."""

import copy

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from hostile import small_cloth


@wp.func
def swirl(x: wp.vec3, v: wp.vec3, t: float):
    return wp.vec3(-x[2], 0.0, x[0]) * wp.sin(10.0 * t) * 0.01


@pytest.mark.parametrize("solver", ["verlet", "implicit-euler"])
def test_a_batch_with_a_field_builds_its_worlds_alone(solver):
    b = small_cloth()
    b.add_force(pd.Field(swirl))
    batch = pd.Batch(b, 2, vary={"dt": [1e-3, 2e-3], "stiffness_scale": [1.0, 2.0]})
    batch.run(solver, None, 30)
    for w in range(2):
        builder, dt = batch.world_builder(w)
        s = builder.build()
        s.run(pd.make_solver(solver), dt, 30)
        np.testing.assert_array_equal(s.positions(), batch.positions(w))


def test_a_builder_with_a_field_deep_copies_sharing_the_function():
    b = small_cloth()
    field = b.add_force(pd.Field(swirl))
    clone = copy.deepcopy(b)
    copied = [f for f in clone._forces if isinstance(f, pd.Field)]
    assert len(copied) == 1 and copied[0] is not field and copied[0].fn is swirl
