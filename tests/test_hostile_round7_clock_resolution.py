"""Hostile round 7: in a float32 system the kernels get the clock in float32; late in a long run
(t = 1e5 s, where float32 numbers are 7.8 ms apart) a step of 1 ms did not advance the time that a
field or a moving shape reads: it stood still for 4 steps, then jumped by 7.8 ms, in silence. The
oracle: a field f = t - 1e5 s on a 1 kg particle from rest, one symplectic-Euler step of 1 ms from
t = 1e5 s + 3 ms, gives v = 3 ms x dt = 3e-6 m/s; float32 gave 0 (the field read t = 1e5 s). Such a run is now refused before its first step, naming the time, the resolution, the step
and what reads the time (``validate.clock_resolution``); parts that do not read the time run on."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd

T0 = 1.0e5


@wp.func
def since_t0(x: typing.Any, v: typing.Any, t: typing.Any):
    return type(x)(x.dtype(t) - x.dtype(100000.0), x.dtype(0.0), x.dtype(0.0))


def _field_system(precision):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=1.0)
    b.add_force(pd.Field(since_t0))
    s = b.build(precision=precision)
    s.time = T0 + 3e-3
    return s


def test_float64_reads_the_clock_to_the_closed_form():
    s = _field_system("float64")
    s.run(pd.SymplecticEuler(), 1e-3, 1)
    assert s.velocities()[0, 0] == pytest.approx(3e-3 * 1e-3, rel=1e-6)


def test_float32_refuses_a_clock_that_cannot_advance_by_a_step():
    s = _field_system("float32")
    with pytest.raises(pd.SceneError, match=r"^run: 1 steps of 0\.001 s: the run ends at t = 100000 s, where "
                                            r"float32 resolves only 0\.00781 s, more than a step \(dt = 0\.001 s\): the "
                                            r"time that field:since_t0 reads would stand still"):
        s.run(pd.SymplecticEuler(), 1e-3, 1)
    assert s.step_count == 0 and s.time == T0 + 3e-3
    s.run(pd.SymplecticEuler(), 0.01, 10)  # a step the clock resolves there runs
    assert np.isfinite(s.velocities()).all()


def test_a_moving_shape_reads_the_clock_too_a_still_scene_does_not():
    b = pd.Builder()
    b.add_particle((0.0, 1.0, 0.0), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sphere((0.0, -1.0, 0.0), 0.5, velocity=(0.1, 0.0, 0.0))
    s = b.build()
    s.time = T0
    with pytest.raises(pd.SceneError, match="the time that sphere 0 reads"):
        s.run(pd.SymplecticEuler(), 1e-3, 10)
    b = pd.Builder()
    b.add_particle((0.0, 1.0, 0.0), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sphere((0.0, -1.0, 0.0), 0.5)  # still: its pose reads no time
    s = b.build()
    s.time = T0
    s.run(pd.SymplecticEuler(), 1e-3, 10)
    assert s.step_count == 10
