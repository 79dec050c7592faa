"""User functions of the wrong return type: a force field returning a scalar is refused (pd.SceneError naming
it) instead of being broadcast to a force of (s, s, s) newtons, an SDF collider returning anything but
(distance, normal) is refused instead of ending in Warp's code-generation traceback; a vec3 field still pushes
by its closed form, and a sphere's SDF holds a particle on its top."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def scalar_generic(x: typing.Any, v: typing.Any, t: typing.Any):
    return t * type(t)(0.0) + type(t)(1.0)


@wp.func
def scalar_annotated(x: wp.vec3, v: wp.vec3, t: float):
    return 1.0


@wp.func
def push_x(x: typing.Any, v: typing.Any, t: typing.Any):
    return type(x)(type(t)(2.0), type(t)(0.0), type(t)(0.0))


def _particle(fn, precision):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=0.5)
    b.add_force(pd.Field(fn))
    return b.build(device="cpu", precision=precision)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("fn", [scalar_generic, scalar_annotated], ids=["generic", "annotated"])
def test_a_field_returning_a_scalar_is_a_scene_error_naming_it(fn, precision):
    with pytest.raises(pd.SceneError, match=f"field function '{fn.key}' must return a vec3 force"):
        _particle(fn, precision).run(pd.SymplecticEuler(), 1e-3, 1)


def test_a_vec3_field_pushes_by_its_closed_form():
    system = _particle(push_x, "float64")
    h, n = 1e-3, 10
    system.run(pd.SymplecticEuler(), h, n)
    a = 2.0 / 0.5  # F / m
    assert np.allclose(system.positions()[0], [a * h * h * n * (n + 1) / 2.0, 0.0, 0.0], rtol=1e-12, atol=0.0)


@wp.func
def sdf_normal_only(x: typing.Any, t: typing.Any):
    return x


@wp.func
def sdf_sphere(x: typing.Any, t: typing.Any):
    r = wp.length(x)
    return r - type(t)(1.0), x / r


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_an_sdf_returning_only_a_vector_is_a_scene_error_naming_it(precision):
    b = pd.Builder()
    b.add_particle((0.0, 2.0, 0.0), mass=0.5)
    b.add_sdf_collider(sdf_normal_only)
    with pytest.raises(pd.SceneError, match="function 'sdf_normal_only' must return \\(distance, normal: vec3\\)"):
        b.build(device="cpu", precision=precision).run(pd.SymplecticEuler(), 1e-3, 1)


def test_an_sdf_of_the_right_type_holds_a_particle_on_the_sphere():
    b = pd.Builder()
    b.add_particle((0.0, 1.05, 0.0), mass=0.5)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sdf_collider(sdf_sphere, restitution=0.0)
    system = b.build(device="cpu", precision="float64")
    system.run(pd.SymplecticEuler(), 1e-3, 500)
    assert abs(np.linalg.norm(system.positions()[0]) - 1.0) < 1e-3  # resting on the top, not inside
