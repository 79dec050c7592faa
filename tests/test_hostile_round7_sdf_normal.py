"""Hostile round 7: a user SDF collider (``Builder.add_sdf_collider(fn)``) whose function returns a
normal with no direction (zero, NaN) where a particle touches it. The kernels normalized the zero
vector to zero: the contact plane had no normal, so the particle fell through the surface in
silence (the oracle: a surface at y = 0 that a particle dropped from 5 cm at 1 m/s reaches at
t = 0.0487 s, and ends 0.35 m below at t = 0.2 s). It is now a blow-up at the touching step whose
InstabilityError names the collider, the value and where, not dt."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def flat_zero(x: typing.Any, t: typing.Any):
    return x[1], type(x)()


@wp.func
def flat_nan(x: typing.Any, t: typing.Any):
    return x[1], type(x)(x.dtype(wp.nan), x[1], x[1])


@wp.func
def flat_good(x: typing.Any, t: typing.Any):
    return x[1], type(x)(x.dtype(0.0), x.dtype(2.0), x.dtype(0.0))  # (not unit: normalized, fine)


def _builder(fn):
    b = pd.Builder()
    b.add_particle((0.0, 0.05, 0.0), velocity=(0.0, -1.0, 0.0), mass=1.0)
    b.add_particle((3.0, 10.0, 0.0), mass=1.0)  # far from the surface all along
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sdf_collider(fn)
    return b


def _touch_time():  # 0.05 = t + g t^2 / 2
    g = 9.81
    return (-1.0 + np.sqrt(1.0 + 2 * g * 0.05)) / g


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("solver", ["SymplecticEuler", "Verlet", "RK4"])
@pytest.mark.parametrize("fn", [flat_zero, flat_nan])
def test_a_normal_with_no_direction_is_a_blow_up_naming_the_collider(fn, solver, precision):
    s = _builder(fn).build(precision=precision)
    dt = 1e-3
    with pytest.raises(pd.InstabilityError) as got:
        s.run(getattr(pd, solver)(), dt, 200)
    message = str(got.value)
    assert f"sdf:{fn.key}" in message and "normal" in message and "reduce dt" not in message
    assert got.value.particle == 0
    assert abs(got.value.time - _touch_time()) < 3 * dt  # where it touches, not later
    # the system holds the last good state: above the surface, finite
    x = s.positions()
    assert np.isfinite(x).all() and x[0, 1] >= -1e-6


def test_the_reference_step_and_a_batch_name_it_too():
    s = _builder(flat_zero).build()
    solver = pd.SymplecticEuler()
    with pytest.raises(pd.InstabilityError, match="sdf:flat_zero returned distance .* normal \\(0, 0, 0\\)"):
        for _ in range(200):
            solver.step(s, 1e-3)
    batch = pd.Batch(_builder(flat_zero), 2)
    batch.run(pd.SymplecticEuler(), 1e-3, 200)
    assert list(batch.blown_up()) == [0, 1]
    assert "sdf:flat_zero returned" in str(batch.failure(0))


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_a_good_normal_still_holds_the_particle_above(precision):
    s = _builder(flat_good).build(precision=precision)
    for _ in range(20):
        s.run(pd.SymplecticEuler(), 1e-3, 10)
        assert s.positions()[0, 1] >= -1e-6
