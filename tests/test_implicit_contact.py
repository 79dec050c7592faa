"""Implicit Euler with shape colliders at large steps: the colliders respond from the acceleration
the step applied (dv / h and the normal push the contact force took out), so a cloth draped at
dt = 10 ms (25x the scene's explicit step) stays outside the sphere and the table and does not
gain energy; the fast path gives the reference path's bits."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenes import get_scene

SPHERE_C, SPHERE_R = np.array([-0.25, 0.6, 0.0]), 0.2
TABLE_C, TABLE_H = np.array([0.0, 0.2, 0.0]), np.array([0.6, 0.2, 0.5])
THICKNESS = 0.005


def _distances(x):
    """Distances [m] of each particle to the drape's sphere and table (their surfaces, no thickness)."""
    sphere = np.linalg.norm(x - SPHERE_C, axis=1) - SPHERE_R
    q = np.abs(x - TABLE_C) - TABLE_H
    table = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return sphere, table


def test_drape_with_implicit_euler_at_large_steps_stays_outside_and_calm():
    system = get_scene("drape").builder(8, 0).build()
    mass = system.masses.sum()
    x0 = system.positions()
    solver = pd.ImplicitEuler()
    dt, steps = 0.01, 90
    worst_sphere = worst_table = np.inf
    for _ in range(steps):
        system.run(solver, dt, 1)
        x = system.positions()
        sphere, table = _distances(x)
        worst_sphere, worst_table = min(worst_sphere, sphere.min()), min(worst_table, table.min())
        # no energy from nowhere: kinetic energy below what the fall from the start released
        drop = mass * 9.81 * max(0.0, x0[:, 1].mean() - x[:, 1].mean() + 0.05)
        assert system.kinetic_energy() <= drop + 1e-3, (system.time, system.kinetic_energy(), drop)
    # the cloth lay on both (it reached them), and no particle was ever inside either (thickness kept)
    assert worst_sphere == pytest.approx(THICKNESS, abs=2e-4)
    assert worst_table == pytest.approx(THICKNESS, abs=2e-4)
    assert x[:, 1].min() >= 0.0


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_implicit_fast_path_equals_reference_through_contact(precision):
    fast = get_scene("drape").builder(5, 0).build(precision=precision)
    ref = get_scene("drape").builder(5, 0).build(precision=precision)
    s_fast, s_ref = pd.ImplicitEuler(), pd.ImplicitEuler()
    fast.run(s_fast, 0.01, 35)  # 0.35 s: the cloth has met the sphere
    for _ in range(35):
        s_ref.step(ref, 0.01)
    assert _distances(ref.positions())[0].min() < 2 * THICKNESS
    np.testing.assert_array_equal(fast.positions(), ref.positions())
    np.testing.assert_array_equal(fast.velocities(), ref.velocities())


def test_the_chooser_gives_implicit_euler_a_contact_bounded_large_step_that_holds():
    from particledyn.scenes import IMPLICIT_CONTACT_OMEGA_DT, choose

    sc = get_scene("drape")
    system = sc.builder(16, 0).build()
    choice = choose(sc, system, "implicit-euler")
    w = system.omega_max()
    assert choice.dt == pytest.approx(IMPLICIT_CONTACT_OMEGA_DT / w)
    assert choice.dt > 10 * sc.dt and "colliders' contact" in choice.reason
    # a fine drape picks implicit Euler by itself at that bound (its explicit step is tiny)
    fine = sc.builder(192, 0).build()
    auto = choose(sc, fine)
    assert auto.solver.name == "implicit-euler"
    assert auto.dt == pytest.approx(IMPLICIT_CONTACT_OMEGA_DT / fine.omega_max())

    mass, y0 = system.masses.sum(), system.positions()[:, 1].mean()
    solver = choice.solver
    worst_sphere = worst_table = np.inf
    for _ in range(int(0.9 / choice.dt)):
        system.run(solver, choice.dt, 1)
        x = system.positions()
        sphere, table = _distances(x)
        worst_sphere, worst_table = min(worst_sphere, sphere.min()), min(worst_table, table.min())
        released = mass * 9.81 * (y0 - x[:, 1].mean())
        assert system.kinetic_energy() <= released + 1e-3, system.time
    assert worst_sphere == pytest.approx(THICKNESS, abs=2e-4)
    assert worst_table == pytest.approx(THICKNESS, abs=2e-4)
