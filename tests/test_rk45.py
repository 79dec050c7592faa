"""RK45 (Dormand-Prince 5(4)) against the closed-form damped spring: tolerance, exact dt, FSAL."""

import math

import numpy as np
import pytest

import particledyn as pd

K, M, KD, X0 = 4.0, 1.0, 0.4, 0.3


def damped_spring(precision="float64", device="cpu"):
    """One particle on a zero-rest damped spring to a nailed anchor: x'' = -(k/m) x - (kd/m) x'."""
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle((X0, 0, 0), mass=M)
    b.nail(anchor)
    b.add_spring(anchor, p, K, KD, rest_length=0.0)
    return b.build(device=device, precision=precision)


def exact_x(t):
    """Underdamped closed form from x0 = X0, v0 = 0."""
    w = math.sqrt(K / M)
    zeta = KD / M / (2 * w)
    wd = w * math.sqrt(1 - zeta**2)
    return math.exp(-zeta * w * t) * (X0 * math.cos(wd * t) + zeta * w * X0 / wd * math.sin(wd * t))


def test_meets_tolerance_and_works_harder_as_it_tightens():
    accepted = []
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        system = damped_spring()
        solver = pd.RK45(rtol=rtol, atol=1e-3 * rtol)
        for _ in range(4):
            solver.step(system, 0.5)
        error = abs(system.positions()[1, 0] - exact_x(2.0))
        assert error < 3.0 * rtol * X0, (rtol, error)
        accepted.append(solver.accepted_steps)
    assert all(a < b for a, b in zip(accepted, accepted[1:])), accepted


def test_advances_exactly_dt(device, precision):
    system = damped_spring(precision, device)
    solver = pd.make_solver("rk45", rtol=1e-9 if precision == "float64" else 2e-5, atol=1e-12)
    dt = 0.7364
    solver.step(system, dt)
    assert system.time == dt
    assert solver.accepted_steps > 3  # it substepped
    x = float(system.positions()[1, 0])
    tol = 1e-8 if precision == "float64" else 2e-5
    assert x == pytest.approx(exact_x(dt), abs=tol)
    # the answer is that of t = dt: a step as short as 0.1 % would be visibly off
    assert abs(x - exact_x(dt * 1.001)) > 10 * tol


def test_fsal_and_remembered_step_size():
    system = damped_spring()
    solver = pd.RK45(rtol=1e-6, atol=1e-9)
    solver.step(system, 0.5)
    rejected, h = solver.rejected_steps, solver.step_size
    assert rejected > 0 and 0.05 < h < 0.5  # started from dt = 0.5, which was too large
    accepted = solver.accepted_steps
    for _ in range(20):  # outer steps much shorter than the tolerance allows: one internal step each
        solver.step(system, 0.01)
    assert solver.accepted_steps == accepted + 20 and solver.rejected_steps == rejected
    assert solver.step_size >= h  # not shrunk to the short outer steps
    # FSAL: 6 evaluations per internal step (accepted or rejected), plus the very first stage
    assert system.eval_count == 1 + 6 * (solver.accepted_steps + solver.rejected_steps)


def test_an_edit_between_steps_invalidates_the_first_stage():
    system = damped_spring()
    solver = pd.RK45()
    solver.step(system, 0.1)
    state = system.get_state().numpy()
    state[3 * 2 + 3] = 0.5  # particle 1's x-velocity, set from outside
    system.set_state(state)
    evals, attempts = system.eval_count, solver.accepted_steps + solver.rejected_steps
    solver.step(system, 0.1)
    new_attempts = solver.accepted_steps + solver.rejected_steps - attempts
    assert system.eval_count - evals == 1 + 6 * new_attempts  # f at the edited state, not the stale one


def test_stiff_cloth_substeps_stably():
    from particledyn.scenes.stiff import stiff_cloth

    system = stiff_cloth(size=4).build(precision="float64")
    solver = pd.RK45(rtol=1e-4, atol=1e-7)
    solver.step(system, 1e-2)
    assert np.isfinite(system.positions()).all()
    # stability, not accuracy, limits the internal step: about omega_max h ~ 3
    assert solver.step_size * system.omega_max() < 6.0


def test_options_are_checked():
    for bad in ({"rtol": -1.0}, {"rtol": 0.0, "atol": 0.0}, {"atol": float("nan")}, {"max_steps": 0}):
        with pytest.raises(pd.SceneError):
            pd.make_solver("rk45", **bad)


def _cloth(precision, n=8, ks=200.0):
    b = pd.Builder()
    grid = b.add_cloth_grid(n, n, 1.0 / (n - 1), mass=1e-3, stiffness=ks, damping=0.01)
    b.nail([grid[0, 0], grid[0, -1]])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision=precision)


@pytest.mark.parametrize("name", ["rk45", "dop853"])
def test_float32_defaults_take_stability_sized_steps_not_rounding_noise_sized(name):
    system = _cloth("float32")
    solver = pd.make_solver(name)
    solver.step(system, 0.05)
    # stability-limited internal steps are omega_max h ~ 1..6; steps chasing float32 rounding of the
    # error estimate were ~100x smaller (2.4e-6 s on the default hanging cloth, omega_max h ~ 0.006)
    assert solver.step_size * system.omega_max() > 0.3, solver.step_size
    assert solver.rtol >= 100 * np.finfo(np.float32).eps
    # and the answer agrees with float64 to the float32 tolerance
    ref = _cloth("float64")
    pd.make_solver(name, rtol=1e-9, atol=1e-12).step(ref, 0.05)
    assert np.abs(system.positions() - ref.positions()).max() < 1e-3


def test_unresolvable_tolerances_are_refused_before_the_first_step():
    system = _cloth("float32", n=3)
    with pytest.raises(pd.SceneError, match=r"rk45: rtol=1e-06, atol=1e-09 are below what float32 resolves"):
        pd.RK45(rtol=1e-6, atol=1e-9).step(system, 0.01)
    assert system.time == 0.0 and system.eval_count == 0
