"""``Batch.run(5, dt, n)`` (or any object without a solver's ``name``): the refusal said ``got None``,
naming a value never given. Now it names the object given; a solver the batch does not step is still
named by its name."""

import pytest

import particledyn as pd
from hostile import two_particles


@pytest.mark.parametrize("solver,says", [
    (5, r"got 5, which is no solver$"),
    (object, r"got <class 'object'>, which is no solver$"),
    (pd.BDF2(), r"got 'bdf2'$"),
])
def test_the_refusal_names_what_was_given(solver, says):
    batch = pd.Batch(two_particles(), 2, device="cpu")
    with pytest.raises(pd.SceneError, match=r"^pd\.Batch steps symplectic-euler, .*; " + says):
        batch.run(solver, 1e-3, 1)
