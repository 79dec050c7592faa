"""``MouseSpring.move`` on the unbound spring (the one given to ``Builder.add_force``) was an
AttributeError (it wrote a device array that only the bound copy has); it now sets the target that
the systems built from it take, as ``release`` sets the particle. The bound copy's edits stay array
writes that the captured graphs read (tests/test_fastpath.py); after ``system.mark_changed()``, as
its docstring says, the steps are those of a system built with the spring so."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


def test_move_on_the_unbound_spring_sets_the_target_its_systems_take():
    m = pd.MouseSpring()
    m.move((1.0, 2.0, 3.0))
    assert m.target.tolist() == [1.0, 2.0, 3.0]
    b = small_cloth()
    b.add_force(m)
    s = b.build()
    bound = next(f for f in s.forces if isinstance(f, pd.MouseSpring))
    assert bound.target.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("solver", ["verlet", "rk45", "bdf2"])
def test_a_grab_then_mark_changed_steps_as_a_system_built_with_it(solver):
    def scene():
        b = small_cloth()
        b.add_force(pd.MouseSpring(stiffness=50.0, damping=0.1))
        return b

    s = scene().build()
    run = pd.make_solver(solver)
    s.run(run, 1e-3, 10)
    next(f for f in s.forces if isinstance(f, pd.MouseSpring)).grab(8, (0.5, 0.5, 0.5))
    s.mark_changed()
    y, t = s.get_state().numpy().copy(), s.time
    s.run(run, 1e-3, 10)
    ref = scene().build()
    next(f for f in ref.forces if isinstance(f, pd.MouseSpring)).grab(8, (0.5, 0.5, 0.5))
    ref.set_state(y)
    ref.time = t
    ref.run(pd.make_solver(solver), 1e-3, 10)
    np.testing.assert_array_equal(s.positions(), ref.positions())
