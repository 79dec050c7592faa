"""``batch.run(solver, dt, n)`` with something that is not a solver (``5``, a list): the refusal said
``got None`` (the missing ``name`` attribute), naming nothing that was given. Now it shows the value
given; a solver of no batched form is still named by its name."""

import pytest

import particledyn as pd
from hostile import small_cloth


@pytest.mark.parametrize("solver,got", [(5, "got 5"), ([1], "got [1]"), (pd.BDF2(), "got 'bdf2'"),
                                        ("bdf2", "got 'bdf2'")])
def test_the_refusal_names_what_was_given(solver, got):
    batch = pd.Batch(small_cloth(), 2)
    with pytest.raises(pd.SceneError, match=r"pd.Batch steps symplectic-euler, .*; " + got.replace("[", r"\[")
                       .replace("]", r"\]") + "$"):
        batch.run(solver, 1e-3, 1)
    assert batch.step_counts().tolist() == [0, 0]
