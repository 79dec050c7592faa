"""An implicit solver's options changed between runs (``solver.tol = ...`` after a run). ``system.run`` kept the
stepper made with the earlier options, whose conjugate gradients hold tol and max_iter (and the reference
path's workspace likewise): a run at tol 1e-1 then at 1e-12 still stopped at a residual of ~0.06 (2.5e-4 m from the
same runs by two solvers);
and the attributes took anything (``tol = nan`` ran). Now the options are checked when set, and a stepper or
workspace made with other options is made again."""

import math

import numpy as np
import pytest

import particledyn as pd


def cloth():
    b = pd.Builder()
    g = b.add_cloth_grid(6, 6, 0.1, mass=0.01, stiffness=1e4, damping=0.01)
    b.nail(g[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision="float64")


def steps(system, solver, path, n=5):
    if path == "run":
        system.run(solver, 1e-2, n)
    else:
        for _ in range(n):
            solver.step(system, 1e-2)


@pytest.mark.parametrize("path", ["run", "step"])
@pytest.mark.parametrize("solver", [pd.ImplicitEuler, pd.BDF2])
@pytest.mark.parametrize("preconditioner", ["jacobi", "multigrid"])
def test_a_tol_changed_between_runs_is_the_one_used(path, solver, preconditioner):
    s1 = cloth()
    one = solver(tol=1e-1, preconditioner=preconditioner)
    steps(s1, one, path)
    assert one.last_residual > 1e-3
    one.tol = 1e-12
    steps(s1, one, path)
    assert one.last_residual <= 1e-12  # (was ~0.06-0.1: the solve still stopped at 1e-1)
    if solver is pd.ImplicitEuler:  # (one step's memory: two solvers give the same steps; BDF2 keeps its last step)
        s2 = cloth()
        steps(s2, solver(tol=1e-1, preconditioner=preconditioner), path)
        steps(s2, solver(tol=1e-12, preconditioner=preconditioner), path)
        assert np.abs(s1.positions() - s2.positions()).max() < 1e-12


def test_a_max_iter_lowered_between_runs_is_the_one_used():
    s = cloth()
    solver = pd.ImplicitEuler(tol=1e-10)
    s.run(solver, 1e-2, 2)
    solver.max_iter = 1
    with pytest.raises(pd.InstabilityError, match=r"after 1 iterations \(max_iter = 1\)"):
        s.run(solver, 1e-2, 2)


@pytest.mark.parametrize("name,value,match", [
    ("tol", math.nan, "implicit-euler: tol"), ("tol", 0.0, r"tol must be in \(0, 1\)"), ("tol", 1.5, "tol must be"),
    ("max_iter", 0, "implicit-euler: max_iter"), ("max_iter", 2.5, "implicit-euler: max_iter"),
    ("check_every", 0, "implicit-euler: check_every"), ("preconditioner", "ilu", "implicit-euler"),
    ("refresh_every", 0, "implicit-euler: refresh_every"),
])
def test_options_set_after_construction_are_checked(name, value, match):
    solver = pd.ImplicitEuler()
    with pytest.raises(pd.SceneError, match=match):
        setattr(solver, name, value)


def spring():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1.2, 0, 0), mass=1.0)
    b.add_spring(0, 1, stiffness=100.0)
    return b.build(precision="float64")


@pytest.mark.parametrize("solver", [pd.RK45, pd.DOP853])
def test_an_adaptive_tolerance_set_after_construction_holds_on_every_system(solver):
    """The adaptive solvers' rtol set after a run held on that system, but the next system (and pd.Batch) resolved
    the constructor's again, in silence (rtol went back to 1e-3); ``rtol = nan`` ran until the step control gave up."""
    a = solver(rtol=1e-3, atol=1e-6)
    spring().run(a, 0.01, 2)
    a.rtol = 1e-10
    other = spring()
    other.run(a, 0.01, 10)
    assert a.rtol == 1e-10
    fresh = spring()
    fresh.run(solver(rtol=1e-10, atol=1e-6), 0.01, 10)
    assert np.array_equal(other.positions(), fresh.positions())
    for bad in (math.nan, -1.0, "1e-3"):
        with pytest.raises(pd.SceneError, match=f"{a.name}: rtol"):
            a.rtol = bad
    with pytest.raises(pd.SceneError, match="rtol and atol must not both be 0"):
        a.rtol, a.atol = 0.0, 0.0
