"""DOP853 (Dormand-Prince 8(5,3)) against the closed-form damped spring and SciPy's DOP853."""

import math

import numpy as np
import pytest

import particledyn as pd
from particledyn.solvers.dop853 import tableau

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


def test_tableau_is_consistent():
    c, a, e = tableau()
    np.testing.assert_allclose(a[1:12].sum(axis=1), c[1:], atol=1e-14)  # c_s = sum_j a_sj
    assert a[12].sum() == pytest.approx(1.0, abs=1e-14)                 # sum b = 1
    assert abs(e[0].sum()) < 1e-14 and abs(e[1].sum()) < 1e-14          # error weights of order >= 1
    # the order conditions up to 8 for the bushy trees: sum b c^(q-1) = 1/q
    for q in range(1, 9):
        assert a[12] @ c ** (q - 1) == pytest.approx(1.0 / q, abs=1e-13), q


def test_tableau_matches_scipy():
    coeffs = pytest.importorskip("scipy.integrate._ivp.dop853_coefficients")
    c, a, e = tableau()
    np.testing.assert_array_equal(c, coeffs.C[:12])
    np.testing.assert_array_equal(a[:12], coeffs.A[:12, :12])
    np.testing.assert_array_equal(a[12], coeffs.B)
    np.testing.assert_array_equal(e[0], coeffs.E5[:12])
    np.testing.assert_array_equal(e[1], coeffs.E3[:12])


def test_meets_its_tolerance_on_the_damped_spring():
    steps = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
        system = damped_spring()
        solver = pd.DOP853(rtol=rtol, atol=1e-3 * rtol)
        for _ in range(4):
            solver.step(system, 0.5)
        error = abs(system.positions()[1, 0] - exact_x(2.0))
        assert error < 3.0 * rtol * X0, (rtol, error)
        steps.append(solver.accepted_steps)
    assert all(a <= b for a, b in zip(steps, steps[1:])) and steps[0] < steps[-1], steps


def test_observed_order_8_at_fixed_step():
    dts = np.array([0.4, 0.2, 0.1])
    errors = []
    for dt in dts:
        system = damped_spring()
        solver = pd.DOP853(adaptive=False)
        system.run(solver, dt, int(round(4.0 / dt)))
        assert solver.accepted_steps == int(round(4.0 / dt)) and solver.rejected_steps == 0
        errors.append(abs(system.positions()[1, 0] - exact_x(4.0)))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert errors[-1] > 1e-13  # still above rounding: the slope measures the method
    assert abs(slope - 8.0) < 0.3, (slope, errors)


def test_takes_the_steps_of_scipys_dop853():
    integrate = pytest.importorskip("scipy.integrate")

    def f(t, y):  # the free particle's 6 state components: same norm, same controller
        return np.concatenate([y[3:], -(K / M) * y[:3] - (KD / M) * y[3:]])

    for rtol in (1e-4, 1e-7, 1e-10):
        system = damped_spring()
        solver = pd.DOP853(rtol=rtol, atol=1e-3 * rtol)
        solver.step(system, 10.0)
        peer = integrate.solve_ivp(f, (0.0, 10.0), [X0, 0, 0, 0, 0, 0], method="DOP853", rtol=rtol, atol=1e-3 * rtol)
        accepted = peer.t.size - 1  # SciPy: nfev = f(y0) + the initial-step probe + 12 per attempted step
        attempted = (peer.nfev - 2) // 12
        assert abs(solver.accepted_steps - accepted) <= max(2, 0.03 * accepted), (rtol, solver.accepted_steps, accepted)
        assert abs(solver.rejected_steps - (attempted - accepted)) <= 2, (rtol, solver.rejected_steps)
        assert abs(system.eval_count - peer.nfev) <= max(24, 0.03 * peer.nfev)
        assert abs(system.positions()[1, 0] - peer.y[0, -1]) < 10 * rtol * X0


def test_advances_exactly_dt(device, precision):
    system = damped_spring(precision, device)
    solver = pd.make_solver("dop853", rtol=1e-10 if precision == "float64" else 2e-5, atol=1e-12)
    dt = 0.7364
    solver.step(system, dt)
    assert system.time == dt
    assert solver.accepted_steps > 2  # it substepped
    x = float(system.positions()[1, 0])
    tol = 1e-8 if precision == "float64" else 2e-5
    assert x == pytest.approx(exact_x(dt), abs=tol)
    assert abs(x - exact_x(dt * 1.001)) > 10 * tol  # the answer is that of t = dt


def test_fsal_evaluation_count_and_remembered_step():
    system = damped_spring()
    solver = pd.DOP853(rtol=1e-8, atol=1e-11)
    solver.step(system, 1.0)
    h = solver.step_size
    assert 0.01 < h < 1.0
    accepted = solver.accepted_steps
    for _ in range(10):  # outer steps shorter than the tolerance allows: one internal step each
        solver.step(system, 0.01)
    assert solver.accepted_steps == accepted + 10 and solver.step_size >= h
    # f(y0), the initial-step probe, then 12 evaluations per internal step (the last one is the next first)
    assert system.eval_count == 2 + 12 * (solver.accepted_steps + solver.rejected_steps)


def test_defaults_follow_the_precision_and_unresolvable_tolerances_are_refused():
    for name, precision, rtol, atol in (("rk45", "float32", 1e-4, 1e-6), ("rk45", "float64", 1e-6, 1e-9),
                                        ("dop853", "float32", 1e-4, 1e-4), ("dop853", "float64", 1e-6, 1e-9)):
        solver = pd.make_solver(name)
        assert solver.rtol is None
        solver.step(damped_spring(precision), 0.1)
        assert (solver.rtol, solver.atol) == (rtol, atol)
        assert rtol >= 100 * np.finfo(precision).eps
    with pytest.raises(pd.SceneError, match="below what float32 resolves"):
        pd.DOP853(rtol=1e-7, atol=1e-9).step(damped_spring("float32"), 0.1)
    with pytest.raises(pd.SceneError, match="below what float64 resolves"):
        pd.DOP853(rtol=1e-15, atol=0.0).step(damped_spring("float64"), 0.1)
    # an absolute tolerance wide enough for the state's values is resolvable with rtol = 0
    pd.DOP853(rtol=0.0, atol=1e-4).step(damped_spring("float32"), 0.1)
    for bad in ({"rtol": -1.0}, {"rtol": 0.0, "atol": 0.0}, {"atol": float("nan")}, {"max_steps": 0},
                {"first_step": 0.0}, {"rtol": "tight"}):
        with pytest.raises(pd.SceneError):
            pd.make_solver("dop853", **bad)


def test_fixed_step_stability_limits_from_the_stability_polynomial():
    from particledyn.solvers.embedded import stability_polynomial

    c, a, _ = tableau()
    r = stability_polynomial(a[:12], a[12])
    # an order-8 method matches e^z to z^8: r_k = 1/k!
    np.testing.assert_allclose(r[:9], [1.0 / math.factorial(k) for k in range(9)], rtol=1e-12)
    system = damped_spring()  # omega = 2 rad/s (Gershgorin bound 2 sqrt 2), lightly damped
    dt = pd.DOP853(adaptive=False).max_stable_dt(system)
    assert pd.DOP853().max_stable_dt(system) == math.inf
    w = system.omega_max()
    assert 5.0 < dt * w < 6.5  # the imaginary-axis limit 5.96, shifted a little by the damping
    rk45 = pd.RK45(adaptive=False).max_stable_dt(system)
    assert 0.9 < rk45 * w < 3.4


def test_cli_runs_dop853_at_its_defaults(capsys):
    from particledyn.cli import main

    assert main(["run", "hanging-cloth", "--solver", "dop853", "--steps", "3", "--size", "4", "-q"]) == 0
    assert main(["run", "hanging-cloth", "--solver", "dop853", "--steps", "3", "--size", "4", "-q",
                 "--precision", "float64"]) == 0
    assert "Traceback" not in capsys.readouterr().err
