"""The fast path's watchdog and pre-flight check against the reference path's.

Oracle: the reference path (``solver.step`` in a loop) on a copy of the scene. A blow-up inside
``system.run`` must raise InstabilityError naming the same step, time and particle as the
reference, and leave the system at the last good state: equal to a reference run stopped one step
before the blow-up. The pre-flight check (``system.preflight``) must refuse a dt past the solver's
limit before the first step, in ``run`` and in ``step`` alike, leaving the state untouched.

The scenes and helpers are those of tests/test_fastpath.py (their kernels are shared).
"""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from test_fastpath import (DT, FUSED, LIMITED, Push, assert_clock, assert_equivalent, assert_same, cloth_scene, make_solver,
                           other_solvers, prepare, reference, state)


def blowing_up(device="cpu", precision="float32", every=False):
    """The cloth scene at 3x RK4's stable dt: it leaves a 1 km box within a few steps (``every``: the
    every-force scene, whose runs replay graphs: the blow-up happens inside one)."""
    system = cloth_scene(device, precision, every=every)
    system.check_stability = False
    system.blowup_limit = 1.0e3
    return system, 3.0 * system.max_stable_dt(pd.RK4())


def reference_blow_up(system, solver, dt, most=200):
    """Steps until the reference raises; returns (good steps taken, the error)."""
    for k in range(most):
        try:
            solver.step(system, dt)
        except pd.InstabilityError as e:
            return k, e
    raise AssertionError(f"the reference did not blow up in {most} steps")


def first_clause(e) -> str:
    return str(e).split(";")[0]


@pytest.mark.parametrize("split", [0, 1])
@pytest.mark.parametrize("scene", ["cloth", "every"])
@pytest.mark.parametrize("name", LIMITED)
def test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference(device, precision, name, scene, split):
    every = scene == "every"
    ref, dt = blowing_up(device, precision, every)
    good_steps, expected = reference_blow_up(ref, make_solver(name), dt)
    good, _ = blowing_up(device, precision, every)
    reference(good, make_solver(name), dt, good_steps)  # the reference stopped one step before

    fast, _ = blowing_up(device, precision, every)
    start = state(fast)
    solver = make_solver(name)
    with pytest.raises(pd.InstabilityError) as info:
        for steps in (split, 200):  # split = 1: the bad step is in the second run, from the other buffer
            fast.run(solver, dt, steps)
    assert fast.stepper(solver, dt).fused and fast.stepper(solver, dt).capturable == every
    e, exact = info.value, device == "cpu" and not every
    assert (e.step, e.particle) == (expected.step, expected.particle)
    assert e.time == expected.time
    if exact:
        assert first_clause(e) == first_clause(expected)  # "... blew up at step k (t = ...): particle i has ..."
    assert "last good state" in str(e)
    assert_equivalent(fast, good, exact, f"held state, {name}")
    assert np.all(np.isfinite(state(fast)))

    # run again: the same blow-up, the same held state (the watchdog flag was cleared)
    with pytest.raises(pd.InstabilityError) as again:
        fast.run(solver, dt, 200)
    assert (again.value.step, again.value.particle) == (e.step, e.particle)
    assert_equivalent(fast, good, exact, f"held state after a second blow-up, {name}")

    # and from a sane state at a sane dt it runs like the reference
    for system in (fast, good):
        system.set_state(start)
    fast.run(solver, DT, 10)
    reference(good, make_solver(name), DT, 10)  # a fresh solver: the held state was set from outside
    assert_equivalent(fast, good, exact, f"after set_state, {name}")


@pytest.mark.parametrize("name", FUSED + other_solvers())
def test_a_nan_force_inside_run_stops_like_the_reference(device, precision, name):
    # Particle 1 gets a NaN force from t = 10.5 dt on: the step that first evaluates a force there (a
    # stage at t + dt/2 for midpoint and RK4, the end of the step for Verlet) must be the one named.
    def scene():
        return prepare(cloth_scene(device, precision, push=Push(nan_after=10.5 * DT, poison=1)), name)

    ref = scene()
    good_steps, expected = reference_blow_up(ref, make_solver(name), DT, most=40)
    good = scene()
    reference(good, make_solver(name), DT, good_steps)

    fast = scene()
    solver = make_solver(name)
    with pytest.raises(pd.InstabilityError) as info:
        fast.run(solver, DT, 4)
        fast.run(solver, DT, 36)
    e = info.value
    assert type(e) is type(expected)
    assert (e.step, e.particle, e.time) == (expected.step, expected.particle, expected.time)
    stepper = fast.stepper(solver, DT)
    assert_equivalent(fast, good, device == "cpu" or not stepper.fused, f"held state, {name}")


@pytest.mark.parametrize("name", ["symplectic-euler", "implicit-euler", "rk45"])
def test_set_state_still_checks_after_a_failed_run(name):
    # implicit Euler and RK45 raise inside their step (a ConvergenceError, a tolerance failure): the
    # system must not stay "inside a step", where set_state leaves the checking to the watchdog
    system = prepare(cloth_scene(push=Push(nan_after=0.0)), name)
    with pytest.raises(pd.InstabilityError):
        system.run(make_solver(name), DT, 3)
    y = state(system)
    y[5] = np.nan
    with pytest.raises(pd.SceneError, match="not finite"):
        system.set_state(wp.array(y, dtype=wp.float32))  # a Warp array: checked on the device


class ReferenceOnly(pd.SymplecticEuler):
    """Symplectic Euler without a fused step: ``system.run`` falls back to ``step``."""

    def fused_step(self, stepper):
        return None


def test_a_blow_up_in_a_fallback_run_keeps_the_last_good_state():
    ref, dt = blowing_up()
    good_steps, expected = reference_blow_up(ref, ReferenceOnly(), dt)
    good, _ = blowing_up()
    reference(good, ReferenceOnly(), dt, good_steps)
    fast, _ = blowing_up()
    solver = ReferenceOnly()
    with pytest.raises(pd.InstabilityError) as info:
        fast.run(solver, dt, 200)
    assert not fast.stepper(solver, dt).fused
    assert info.value.step == expected.step
    assert_same(fast, good, "fallback run: held state")


@pytest.mark.parametrize("path", ["run", "step", "run, falling back"])
@pytest.mark.parametrize("case", ["at the first step", "right after set_state"])
def test_a_blow_up_leaves_the_state_before_the_bad_step(path, case):
    # before any watchdog check passed, and right after set_state, the last good state is the one
    # the step started from (not the blown-up one, not the trajectory from before set_state)
    # particle 1 is given 2 km/s (beyond the 1 km/s limit): the next step blows up
    y = state(cloth_scene()).reshape(2, -1, 3)
    y[1, 1] = (2.0e3, 0.0, 0.0)
    system = cloth_scene()
    system.blowup_limit = 1.0e3
    solver = ReferenceOnly() if path == "run, falling back" else pd.SymplecticEuler()
    advance = (lambda k: reference(system, solver, DT, k)) if path == "step" else (lambda k: system.run(solver, DT, k))
    if case == "right after set_state":
        advance(5)
    system.set_state(y)
    before, t, n = state(system), system.time, system.step_count
    with pytest.raises(pd.InstabilityError) as info:
        advance(3)
    assert info.value.step == n + 1 and info.value.particle == 1
    assert state(system).tobytes() == before.tobytes(), "the system does not hold the state before the bad step"
    assert (system.time, system.step_count) == (t, n)


def test_a_blowup_limit_lowered_between_runs_takes_effect():
    # the limit is baked into the recorded launches: lowering it must reach them (particle 1 moves at 50 m/s)
    ref, fast = cloth_scene(), cloth_scene()
    rs, fs = pd.SymplecticEuler(), pd.SymplecticEuler()
    reference(ref, rs, DT, 1)
    fast.run(fs, DT, 1)
    y = state(ref).reshape(2, -1, 3)
    y[1, 1] = (50.0, 0.0, 0.0)
    for system in (ref, fast):
        system.set_state(y)
        system.blowup_limit = 10.0  # positions stay below it, particle 1's velocity does not
    with pytest.raises(pd.InstabilityError) as expected:
        reference(ref, rs, DT, 3)
    with pytest.raises(pd.InstabilityError) as info:
        fast.run(fs, DT, 3)
    assert (info.value.step, info.value.particle) == (expected.value.step, expected.value.particle) == (2, 1)


def test_a_nailed_particle_beyond_the_blowup_limit_is_treated_alike():
    outcomes = []
    for advance in (lambda s: reference(s, pd.SymplecticEuler(), DT, 3), lambda s: s.run(pd.SymplecticEuler(), DT, 3)):
        system = cloth_scene()
        y = state(system).reshape(2, -1, 3)
        y[0, 13:15] += (0.0, 20.0, 0.0)  # the pair on their own spring, 20 m up (the spring as it was)
        system.set_state(y)
        system.nail([13, 14])
        system.blowup_limit = 10.0  # beyond the nailed pair; the free particles stay below it
        try:
            advance(system)
            outcomes.append(None)
        except pd.InstabilityError as e:
            outcomes.append((e.step, e.particle))
    assert outcomes[0] == outcomes[1]


def test_the_blown_up_particle_is_named_as_the_reference_names_it():
    # both watchdogs name the smallest particle with a bad component, position or velocity
    # particle 1 (free) too fast, particle 6 (free) too far: both bad after the first step
    y = state(cloth_scene()).reshape(2, -1, 3)
    y[1, 1] = (2.0e3, 0.0, 0.0)
    y[0, 6] = (0.0, 2.0e3, 0.0)
    errors = []
    for advance in (lambda s: reference(s, pd.SymplecticEuler(), DT, 1), lambda s: s.run(pd.SymplecticEuler(), DT, 1)):
        system = cloth_scene()
        system.blowup_limit = 1.0e3
        system.set_state(y)
        with pytest.raises(pd.InstabilityError) as info:
            advance(system)
        errors.append(info.value)
    assert errors[0].step == errors[1].step == 1
    assert errors[1].particle == errors[0].particle


# --- the pre-flight check ------------------------------------------------------------------------


@pytest.mark.parametrize("name", LIMITED)
def test_preflight_refuses_a_dt_past_the_limit_in_run_and_in_step(name):
    system = cloth_scene()
    solver = make_solver(name)
    limit = system.max_stable_dt(solver)
    assert 0.0 < limit < 1.0
    start = state(system)
    for advance in (lambda: system.run(solver, 1.01 * limit, 5), lambda: solver.step(system, 1.01 * limit)):
        with pytest.raises(pd.InstabilityError, match=rf"refused before the first step: dt = .* beyond {name}") as info:
            advance()
        assert info.value.particle == -1 and info.value.step == 0
        assert state(system).tobytes() == start.tobytes() and system.time == 0.0 and system.step_count == 0
    # below the limit both run, and alike
    ref = cloth_scene()
    reference(ref, make_solver(name), 0.99 * limit, 3)
    system.run(solver, 0.99 * limit, 2)
    solver.step(system, 0.99 * limit)
    assert_clock(system, ref)
    # check_stability = False opts out, in both
    system.check_stability = False
    system.run(solver, 1.01 * limit, 2)
    solver.step(system, 1.01 * limit)
    assert system.step_count == 6


def test_preflight_checks_again_when_the_nails_change():
    # unnailing the light particle (1e-4 kg on a 40 N/m spring) lowers the limit: a dt that ran is refused
    system = cloth_scene()
    solver = pd.SymplecticEuler()
    before = system.max_stable_dt(solver)
    freed = cloth_scene()
    freed.unnail(15)
    after = freed.max_stable_dt(solver)
    assert after < 0.8 * before
    dt = 0.5 * (before + after)
    system.run(solver, dt, 2)
    system.unnail(15)
    start = state(system)
    for advance in (lambda: system.run(solver, dt, 2), lambda: solver.step(system, dt)):
        with pytest.raises(pd.InstabilityError, match="refused before the first step"):
            advance()
        assert state(system).tobytes() == start.tobytes() and system.step_count == 2
    system.run(solver, 0.9 * after, 2)
    assert system.step_count == 4
