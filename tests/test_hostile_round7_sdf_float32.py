"""Hostile round 7: a user SDF written for float32 (``fn(x: wp.vec3, t: float)``, documented as cast in
a float64 system) ended in Warp's code-generation error in a float64 system as soon as the swept test
ran ("assigning to existing symbol d (float32) with different type (float64)": the wrapper returned
the function's float32 distance). The wrapper now hands back the system's types; the oracle: a
particle dropped onto the floor y = 0 at 1 m/s stays above it and bounces as the generic SDF's does
(the same float64 arithmetic but for the float32 function's rounding)."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def floor32(x: wp.vec3, t: float):
    return x[1], wp.vec3(0.0, 1.0, 0.0)


@wp.func
def floor_any(x: typing.Any, t: typing.Any):
    return x[1], type(x)(x.dtype(0.0), x.dtype(1.0), x.dtype(0.0))


def _drop(fn):
    b = pd.Builder()
    b.add_particle((0.0, 0.05, 0.0), velocity=(0.0, -1.0, 0.0), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sdf_collider(fn, restitution=0.5)
    return b.build(precision="float64")


@pytest.mark.parametrize("solver", ["SymplecticEuler", "Verlet", "RK4"])
def test_a_float32_sdf_runs_in_a_float64_system_as_the_generic_one(solver):
    s, ref = _drop(floor32), _drop(floor_any)
    lowest = np.inf
    for _ in range(20):
        s.run(getattr(pd, solver)(), 1e-3, 10)
        ref.run(getattr(pd, solver)(), 1e-3, 10)
        lowest = min(lowest, s.positions()[0, 1])
    assert lowest >= -1e-6
    assert np.allclose(s.positions(), ref.positions(), rtol=0, atol=1e-5)
    assert np.allclose(s.velocities(), ref.velocities(), rtol=0, atol=1e-4)
