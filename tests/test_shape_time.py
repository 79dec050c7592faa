"""A moving shape's pose follows the system's time: set by hand, across a particle's nailed
steps, and back through a watchdog rollback. Oracle: particles resting on the top of a box that
rises at V ride at its top, y = h + V t (the box's closed-form position); the fast path
(``system.run``) gives the reference path's (``solver.step``) bits."""

import numpy as np
import pytest

import particledyn as pd

V = 0.2  # the box rises at V [m/s]
HALF = 0.1  # its half height [m]: its top is at y = HALF + V t
DT = 1.0e-3


def top(t):
    return HALF + V * t


def _scene(positions, velocities=None):
    b = pd.Builder()
    x = np.asarray(positions, dtype=float)
    b.add_particles(x, velocities=np.zeros_like(x) if velocities is None else np.asarray(velocities, dtype=float))
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_box((0.0, 0.0, 0.0), (1.0, HALF, 1.0), velocity=(0.0, V, 0.0), restitution=0.0, friction=0.5)
    return b.build()


def _advance(system, steps, fast):
    solver = pd.SymplecticEuler()
    if fast:
        system.run(solver, DT, steps)
    else:
        for _ in range(steps):
            solver.step(system, DT)


def _riding(t0):
    """Two particles on the box's top at t0, moving with it."""
    return _scene([[0.2, top(t0), 0.1], [-0.4, top(t0), -0.3]], [[0.0, V, 0.0]] * 2)


@pytest.mark.parametrize("fast", [False, True])
def test_time_set_by_hand_moves_the_shape_there(fast):
    system = _riding(2.0)
    system.time = 2.0
    _advance(system, 50, fast)
    assert system.time == pytest.approx(2.05)
    np.testing.assert_allclose(system.positions()[:, 1], top(system.time), atol=2e-6)


def test_time_set_by_hand_fast_equals_reference():
    a, b = _riding(2.0), _riding(2.0)
    a.time = b.time = 2.0
    _advance(a, 50, True)
    _advance(b, 50, False)
    np.testing.assert_array_equal(a.positions(), b.positions())
    np.testing.assert_array_equal(a.velocities(), b.velocities())


@pytest.mark.parametrize("fast", [False, True])
def test_a_particle_nailed_for_a_while_lands_on_the_box_where_it_is(fast):
    system = _scene([[0.2, top(0.0), 0.1], [-0.4, 0.3, -0.3]], [[0.0, V, 0.0], [0.0, 0.0, 0.0]])
    system.nail(1)
    _advance(system, 100, fast)  # nailed for 0.1 s at y = 0.3 while the box rises
    system.unnail(1)
    _advance(system, 400, fast)  # it falls onto the top (0.18 m: 0.19 s) and rides it
    np.testing.assert_allclose(system.positions()[:, 1], top(system.time), atol=2e-6)


def test_nailed_fast_equals_reference():
    out = []
    for fast in (True, False):
        system = _scene([[0.2, top(0.0), 0.1], [-0.4, 0.3, -0.3]], [[0.0, V, 0.0], [0.0, 0.0, 0.0]])
        system.nail(1)
        _advance(system, 100, fast)
        system.unnail(1)
        _advance(system, 400, fast)
        out.append((system.positions(), system.velocities()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def _blowing_up():
    # two riders, and a particle off the box thrown sideways: gravity takes its speed past the limit
    # (10 m/s) at t = 1.02 s; the watchdog goes back to the last good state (the reference checks every 50
    # steps, the fast path every step): the shape's pose must go back with the system's time
    system = _scene([[0.2, top(0.0), 0.1], [-0.4, top(0.0), -0.3], [0.0, 5.0, 3.0]],
                    [[0.0, V, 0.0], [0.0, V, 0.0], [2.0, 0.0, 0.0]])
    system.blowup_limit = 10.0
    system.watchdog_every = 50
    return system


@pytest.mark.parametrize("fast", [False, True])
def test_a_rollback_takes_the_shape_back_too(fast):
    system = _blowing_up()
    with pytest.raises(pd.InstabilityError):
        _advance(system, 1200, fast)
    held = system.time
    assert 0.9 < held < 1.06
    np.testing.assert_allclose(system.positions()[:2, 1], top(held), atol=2e-6)
    x, v = system.positions(), system.velocities()  # calm the thrown particle, and go on
    x[2], v[2] = (0.0, 5.0, 3.0), (0.0, 0.0, 0.0)
    system.set_state(np.concatenate([x, v]))
    _advance(system, 60, fast)
    np.testing.assert_allclose(system.positions()[:2, 1], top(system.time), atol=2e-6)
