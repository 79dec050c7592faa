"""One ``pd.RK45`` / ``pd.DOP853`` object stepping two systems, or one system set back to its start: the step-size
controller started the second run from the step size the first ended with, so the same system from the same state
gave other bits than with a fresh solver (1e-10 apart here), depending on what the solver stepped before. Now the
step size carries over only where the solver left that system (same system, the time its last step ended); anywhere
else the first step is estimated afresh, as a fresh solver does, on both paths."""

import numpy as np
import pytest

import particledyn as pd


def cloth(stiffness):
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=stiffness, damping=0.01)
    b.nail(g[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_plane((0.0, -0.05, 0.0), (0.0, 1.0, 0.0), restitution=0.5, friction=0.2)  # (colliders: as in the scenes)
    return b.build(device="cpu", precision="float64")


def steps(solver, system, count, path):
    if path == "fast":
        system.run(solver, 0.01, count)
    else:
        for _ in range(count):
            solver.step(system, 0.01)


@pytest.mark.parametrize("name", ["rk45", "dop853"])
@pytest.mark.parametrize("path", ["fast", "reference"])
def test_a_solver_that_stepped_another_system_gives_a_fresh_solvers_bits(name, path):
    shared = pd.make_solver(name)
    steps(shared, cloth(5000.0), 5, path)  # a stiffer cloth first: a smaller step size at its end
    reused, fresh = cloth(100.0), cloth(100.0)
    steps(shared, reused, 5, path)
    steps(pd.make_solver(name), fresh, 5, path)
    assert np.array_equal(reused.get_state().numpy(), fresh.get_state().numpy())


@pytest.mark.parametrize("name", ["rk45", "dop853"])
@pytest.mark.parametrize("path", ["fast", "reference"])
def test_a_system_set_back_to_its_start_gives_its_first_runs_bits(name, path):
    solver, system = pd.make_solver(name), cloth(100.0)
    start = system.get_state().numpy().copy()
    steps(solver, system, 5, path)
    first = system.get_state().numpy().copy()
    system.set_state(start)
    system.time = 0.0
    steps(solver, system, 5, path)
    assert np.array_equal(system.get_state().numpy(), first)


@pytest.mark.parametrize("name", ["rk45", "dop853"])
def test_a_run_in_pieces_still_gives_one_runs_bits(name):
    whole, pieces = cloth(100.0), cloth(100.0)
    whole.run(pd.make_solver(name), 0.01, 6)
    solver = pd.make_solver(name)
    for _ in range(3):
        pieces.run(solver, 0.01, 2)  # the step size carries over: the solver left the system there
    assert np.array_equal(whole.get_state().numpy(), pieces.get_state().numpy())
