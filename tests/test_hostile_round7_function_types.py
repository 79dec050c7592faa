"""Hostile round 7: a user field (``pd.Field(fn)``) or SDF collider whose arguments mix a generic
``typing.Any`` (or float64) position with a float32 time, ``fn(x: typing.Any, v: typing.Any,
t: float)``, in a float64 system: the field's time could only be float32 there (its resolution
0.06 s at t = 1e6 s), and the scene ended in Warp's code-generation traceback when its kernels were
built (an internal error). It is now a SceneError at build naming the function, the argument, its
annotation and the type the system gives. Annotated all-float32 functions are still cast (the
documented behaviour) and generic ones get the system's precision: the oracle is the time the field
reads back, t = 1 + 1e-10 s (float32 rounds it to 1)."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def any_x_float_t(x: typing.Any, v: typing.Any, t: float):
    return type(x)(x.dtype(t), x.dtype(0.0), x.dtype(0.0))


@wp.func
def vec3d_float_t(x: wp.vec3d, v: wp.vec3d, t: float):
    return wp.vec3d(wp.float64(t), wp.float64(0.0), wp.float64(0.0))


@wp.func
def generic(x: typing.Any, v: typing.Any, t: typing.Any):
    return type(x)(x.dtype(t), x.dtype(0.0), x.dtype(0.0))


@wp.func
def float32_all(x: wp.vec3, v: wp.vec3, t: float):
    return wp.vec3(t, 0.0, 0.0)


@wp.func
def sdf_any_x_float_t(x: typing.Any, t: float):
    return x[1], type(x)(x.dtype(0.0), x.dtype(1.0), x.dtype(0.0))


def _field_system(fn, precision):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=1.0)
    b.add_force(pd.Field(fn))
    return b.build(precision=precision)


@pytest.mark.parametrize("fn", [any_x_float_t, vec3d_float_t])
def test_a_float32_time_in_a_float64_system_is_refused_by_name(fn):
    with pytest.raises(pd.SceneError, match=f"field function '{fn.key}' takes t: float32, but in this float64 "
                                            "system it is given float64: annotate every argument typing.Any"):
        _field_system(fn, "float64")


def test_an_sdf_with_a_float32_time_in_a_float64_system_is_refused_by_name():
    b = pd.Builder()
    b.add_particle((0.0, 1.0, 0.0), mass=1.0)
    b.add_sdf_collider(sdf_any_x_float_t)
    with pytest.raises(pd.SceneError, match="sdf:sdf_any_x_float_t: function 'sdf_any_x_float_t' takes t: float32"):
        b.build(precision="float64")
    assert b.build(precision="float32").particle_count == 1  # (float32 everywhere: what it was written for)


@pytest.mark.parametrize("precision, fn, expected", [
    ("float64", generic, 1.0 + 1e-10),  # the system's precision reaches the field
    ("float32", generic, float(np.float32(1.0 + 1e-10))),
    ("float32", any_x_float_t, float(np.float32(1.0 + 1e-10))),  # float32 time in float32: as written
    ("float64", float32_all, float(np.float32(1.0 + 1e-10))),  # annotated float32 throughout: cast (documented)
])
def test_the_field_reads_the_time_in_its_precision(precision, fn, expected):
    s = _field_system(fn, precision)
    s.time = 1.0 + 1e-10
    force = s.derivative().numpy()[3]  # vdot_x = f_x / m, m = 1
    assert force == expected


@wp.func
def motion_float_t(t: float):
    return wp.vec3(0.0, 0.0, 0.0), wp.vec3(0.0, 0.0, 0.0)


def test_a_shape_motion_with_a_float32_time_in_a_float64_system_is_refused_by_name():
    b = pd.Builder()
    b.add_particle((0.0, 1.0, 0.0), mass=1.0)
    b.add_sphere((0.0, -1.0, 0.0), 0.5, motion=motion_float_t)
    with pytest.raises(pd.SceneError, match="sphere 0: motion 'motion_float_t' takes t: float32, but in this float64 "
                                            "system it is given float64: annotate t typing.Any"):
        b.build(precision="float64")
    s = b.build(precision="float32")
    s.run(pd.SymplecticEuler(), 1e-3, 2)
    assert np.isfinite(s.positions()).all()
