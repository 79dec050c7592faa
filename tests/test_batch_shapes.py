"""Shape colliders in pd.Batch: still shapes run in every world as alone (tests/test_shapes.py);
shapes that depend on time (moving, a motion function, a user SDF) are refused by name, since
their clock is kept per particle, not per world."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def _slide(t: float):
    # offset (0.1 t, 0, 0), velocity (0.1, 0, 0)
    return wp.vec3(0.1 * t, 0.0, 0.0), wp.vec3(0.1, 0.0, 0.0)


@wp.func
def _ground(x: wp.vec3, t: float):
    # d = y, n = +y
    return x[1], wp.vec3(0.0, 1.0, 0.0)


def _scene():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 1.0, 0.0], [0.3, 1.2, 0.0]]))
    b.add_force(pd.Gravity())
    return b


@pytest.mark.parametrize("add, name", [
    (lambda b: b.add_sphere((0, 0, 0), 0.5, velocity=(0.1, 0, 0)), "sphere 0"),
    (lambda b: b.add_box((0, 0, 0), (1, 0.1, 1), angular_velocity=(0, 1, 0)), "box 0"),
    (lambda b: b.add_capsule((0, 0, 0), (1, 0, 0), 0.1, motion=_slide), "capsule 0"),
    (lambda b: b.add_sdf_collider(_ground), "sdf:"),
])
def test_a_batch_refuses_a_shape_that_moves_naming_it(add, name):
    b = _scene()
    b.add_plane((0, -5, 0), (0, 1, 0))  # a still collider before it is fine
    add(b)
    with pytest.raises(pd.SceneError, match=f"collider '{name}.*moves with time"):
        pd.Batch(b, worlds=2, vary={"gravity": np.array([[0.0, -9.81, 0.0], [0.0, -5.0, 0.0]])})


def test_a_batch_takes_still_shapes_and_keeps_particles_outside():
    b = _scene()
    b.add_sphere((0.0, 0.0, 0.0), 0.5, restitution=0.0)
    b.add_box((0.3, 0.0, 0.0), (0.2, 0.6, 0.2), restitution=0.0)
    batch = pd.Batch(b, worlds=2, vary={"gravity": np.array([[0.0, -9.81, 0.0], [0.0, -5.0, 0.0]])})
    batch.run(pd.SymplecticEuler(), 1e-3, 400)
    for w in range(2):
        x = batch.positions(w)
        assert np.linalg.norm(x[0]) >= 0.5 - 1e-5  # resting on the sphere's top
        assert x[1, 1] >= 0.6 - 1e-5  # on the box's top
