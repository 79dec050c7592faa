"""``MouseSpring.grab`` / ``move`` / ``release`` on the bound copy between runs, without a call of
``system.mark_changed()``. The edit was not seen by the solvers' caches: Verlet stepped on with the
end-of-step acceleration from before the grab (8.7 mm off after 10 steps of a small cloth), RK45 with
its stale last derivative and BDF2 with its two-step history across the new force. Now each edit
marks its system changed, so the steps after it are those of a system built with the spring grabbed
and set to the same state. (``move`` on the unbound object was an AttributeError; it now sets the
target that systems built from it take.)"""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


def scene():
    b = small_cloth()
    b.add_force(pd.MouseSpring(stiffness=50.0, damping=0.1))
    return b


def mouse(system):
    return next(f for f in system.forces if isinstance(f, pd.MouseSpring))


@pytest.mark.parametrize("solver", ["verlet", "rk45", "bdf2"])
@pytest.mark.parametrize("edit", ["grab", "move", "release"])
def test_an_edit_between_runs_steps_as_a_system_built_with_it(solver, edit):
    s = scene().build()
    if edit != "grab":
        mouse(s).grab(8, (0.3, 0.2, 0.1))
    run = pd.make_solver(solver)
    s.run(run, 1e-3, 10)
    getattr(mouse(s), edit)(*{"grab": (8, (0.5, 0.5, 0.5)), "move": ((0.5, 0.5, 0.5),), "release": ()}[edit])
    y, t = s.get_state().numpy().copy(), s.time
    s.run(run, 1e-3, 10)

    ref = scene().build()
    if edit != "release":
        mouse(ref).grab(8, (0.5, 0.5, 0.5))
    ref.set_state(y)
    ref.time = t
    ref.run(pd.make_solver(solver), 1e-3, 10)
    np.testing.assert_array_equal(s.positions(), ref.positions())
    np.testing.assert_array_equal(s.velocities(), ref.velocities())


def test_move_on_the_unbound_spring_sets_its_target():
    m = pd.MouseSpring()
    m.move((1.0, 2.0, 3.0))
    assert m.target.tolist() == [1.0, 2.0, 3.0]
