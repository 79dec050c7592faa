"""BDF2 (particledyn/solvers/bdf2.py) against the damped linear spring's closed form, its energy on
an undamped spring, its history's restarts and the nails."""

import math

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenes import get_scene


def anchored_spring(x0, v0, k=100.0, m=1.0, kd=0.0, precision="float64"):
    """One free particle on a zero-rest-length spring to a nailed anchor at the origin (linear)."""
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle(x0, v0, mass=m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=0.0)
    return b.build(device="cpu", precision=precision)


def damped_oscillator(x0, v0, w, c, t):
    """(x(t), v(t)) of x'' = -w^2 x - c x' (underdamped)."""
    z = c / 2.0
    wd = math.sqrt(w * w - z * z)
    a, b = x0, (v0 + z * x0) / wd
    e = math.exp(-z * t)
    x = e * (a * math.cos(wd * t) + b * math.sin(wd * t))
    v = -z * x + e * wd * (-a * math.sin(wd * t) + b * math.cos(wd * t))
    return x, v


def _max_error(solver_class, steps, k=100.0, m=1.0, kd=0.5, T=1.0):
    """The largest phase-space error sqrt(w^2 dx^2 + dv^2) over a run of ``steps`` steps to T."""
    system = anchored_spring((0.1, 0, 0), (0.3, 0, 0), k, m, kd)
    solver = solver_class(tol=1e-13)
    w, h, worst = math.sqrt(k / m), T / steps, 0.0
    for n in range(1, steps + 1):
        solver.step(system, h)
        x, v = damped_oscillator(0.1, 0.3, w, kd / m, n * h)
        worst = max(worst, math.hypot(w * (system.positions()[1, 0] - x), system.velocities()[1, 0] - v))
    return worst


def test_second_order_on_the_damped_spring():
    errors = [_max_error(pd.BDF2, steps) for steps in (50, 100, 200, 400)]
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert all(1.8 < p < 2.3 for p in orders), (errors, orders)
    # backward Euler is first order there: BDF2 is the more accurate at the same dt by far
    assert errors[1] < 0.2 * _max_error(pd.ImplicitEuler, 100)


@pytest.mark.parametrize("dt", [1e-3, 0.05, 1.0, 100.0])
def test_undamped_energy_never_grows(dt):
    k, m = 100.0, 2.0
    system = anchored_spring((0.1, -0.05, 0.02), (0.0, 0.4, 0.1), k, m)
    solver = pd.BDF2(tol=1e-14)

    def energy():
        x, v = system.positions()[1], system.velocities()[1]
        return 0.5 * m * v @ v + 0.5 * k * x @ x

    before = energy()
    for _ in range(40):
        solver.step(system, dt)
        after = energy()
        assert after <= before * (1.0 + 1e-12), (after, before)
        before = after
    assert solver.restarts == 1


def test_history_restarts_after_set_state_dt_change_and_colliders():
    system = anchored_spring((0.1, 0, 0), (0.0, 0, 0))
    solver = pd.BDF2(tol=1e-13)
    for _ in range(3):
        solver.step(system, 0.01)
    assert solver.restarts == 1
    system.set_state(system.get_state().numpy())  # set from outside: the history is no longer the state's
    solver.step(system, 0.01)
    assert solver.restarts == 2
    solver.step(system, 0.01)
    assert solver.restarts == 2
    solver.step(system, 0.02)  # a new dt
    assert solver.restarts == 3
    # a restart step is exactly a backward Euler step
    a, b = anchored_spring((0.1, 0, 0), (0.2, 0, 0)), anchored_spring((0.1, 0, 0), (0.2, 0, 0))
    pd.BDF2(tol=1e-13).step(a, 0.05)
    pd.ImplicitEuler(tol=1e-13).step(b, 0.05)
    assert np.array_equal(a.positions(), b.positions())

    b = pd.Builder()
    b.add_particle((0, 1, 0), mass=1.0)
    b.add_force(pd.Gravity())
    b.add_plane((0, 0, 0), (0, 1, 0))
    falling = b.build(device="cpu", precision="float64")
    solver = pd.BDF2()
    for _ in range(4):
        solver.step(falling, 0.01)
    assert solver.restarts == 4  # colliders respond outside the formula: every step restarts


def test_nails_stay_exactly_put_and_the_cloth_moves():
    system = get_scene("hanging-cloth").builder(size=12).build(device="cpu")
    nailed = system.free.numpy() == 0.0
    x0 = system.positions().copy()
    system.run(pd.make_solver("bdf2"), 1.0 / 60.0, 6)
    assert np.array_equal(system.positions()[nailed], x0[nailed])
    assert np.all(system.velocities()[nailed] == 0.0)
    assert np.all(np.isfinite(system.positions()))
    assert np.abs(system.positions()[~nailed] - x0[~nailed]).max() > 1e-3


def test_listed():
    assert pd.SOLVERS["bdf2"] is pd.BDF2
    assert pd.make_solver("bdf2").order == 2
