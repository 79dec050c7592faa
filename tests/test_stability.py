"""The explicit solvers' stability limits (particledyn/solvers/stability.py) against closed forms: the
Gershgorin bound of a spring, explicit Euler's limit kd / k on a damped spring, and a step past the
limit refused before the first step."""

import numpy as np
import pytest

import particledyn as pd
from reference import oscillator


def test_a_step_past_the_stability_limit_is_refused_up_front():
    system = oscillator(k=1e6, m=1e-3)
    limit = system.max_stable_dt(pd.Verlet())
    for step in (lambda dt: pd.Verlet().step(system, dt), lambda dt: system.run(pd.Verlet(), dt, 10)):
        with pytest.raises(pd.InstabilityError, match=r"refused before the first step: dt = 0\.01 s is beyond verlet"):
            step(1e-2)
    assert system.step_count == 0 and f"{limit:.4g} s" in str(pytest.raises(pd.InstabilityError, step, 1e-2).value)
    with pytest.raises(pd.InstabilityError, match="euler is unstable at every dt on this scene.*symplectic-euler"):
        pd.Euler().step(system, 1e-6)  # an undamped spring: explicit Euler cannot be stable
    system.run(pd.Verlet(), 0.9 * limit, 10)  # below the limit it runs
    assert system.step_count == 10


def test_euler_is_stable_on_a_damped_spring_below_its_estimate():
    # explicit Euler on a damped spring (zeta < 1): stable for h < 2 zeta / omega = kd / k (Rayleigh damping)
    k, kd, m = 100.0, 0.5, 1.0
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle((0.1, 0, 0), (0.0, 0.3, 0.0), m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=0.0)
    system = b.build(precision="float64")
    limit = system.max_stable_dt(pd.Euler())
    # the Gershgorin omega_max (sqrt(2) omega here) only tightens it; the exact limit is kd / k
    assert 0.5 * kd / k < limit <= kd / k * (1 + 1e-9)
    e0 = system.energy()
    system.run(pd.Euler(), 0.99 * limit, 2000)
    assert system.energy() < e0  # decays


def test_stability_estimate_and_solver_limits():
    """Oracle: the Gershgorin bound sqrt(2) omega of a spring to a nail, and RK4's (2 sqrt 2) and
    Verlet's (2) stability intervals on the imaginary axis."""
    system = oscillator(k=400.0, m=1.0)  # omega = 20, Gershgorin bound sqrt(2) * 20
    assert system.omega_max() == pytest.approx(np.sqrt(2) * 20.0)
    assert system.max_stable_dt(pd.RK4()) == pytest.approx(2 * np.sqrt(2) / (np.sqrt(2) * 20.0))
    assert system.max_stable_dt(pd.Verlet()) == pytest.approx(2.0 / (np.sqrt(2) * 20.0))
