"""Shape colliders in pd.Batch: still and moving shapes (a velocity, an angular velocity, a motion
function, a user SDF of time) are posed at each world's own time, so every world of a batch is the
scene run alone, bit for bit on the CPU, and particles stay outside the shapes."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def _slide(t: float):
    # offset (0.1 t, 0, 0), velocity (0.1, 0, 0)
    return wp.vec3(0.1 * t, 0.0, 0.0), wp.vec3(0.1, 0.0, 0.0)


@wp.func
def _rising_ground(x: wp.vec3, t: float):
    # d = y - 0.05 t, n = +y
    return x[1] - 0.05 * t, wp.vec3(0.0, 1.0, 0.0)


def _scene():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.9, 0.0], [0.3, 1.2, 0.0], [-1.0, 0.5, 0.0], [3.0, 0.3, 0.0]]))
    b.add_force(pd.Gravity())
    return b


SHAPES = {
    "velocity": lambda b: b.add_sphere((0, 0, 0), 0.5, velocity=(0.1, 0.2, 0), friction=0.3, restitution=0.0),
    "angular": lambda b: b.add_box((0, 0, 0), (1, 0.4, 1), angular_velocity=(0, 1, 0), friction=0.5),
    "motion": lambda b: b.add_capsule((-1.5, 0, 0), (-0.5, 0, 0), 0.2, motion=_slide, friction=0.2),
    "sdf": lambda b: b.add_sdf_collider(_rising_ground, restitution=0.2),
}
GRAVITY = np.array([[0.0, -9.81, 0.0], [0.0, -5.0, 0.0], [0.5, -9.81, 0.0]])


@pytest.mark.parametrize("kind", list(SHAPES))
def test_each_world_of_a_batch_with_a_moving_shape_is_the_scene_alone(kind):
    b = _scene()
    SHAPES[kind](b)
    batch = pd.Batch(b, worlds=3, vary={"gravity": GRAVITY})
    batch.run(pd.SymplecticEuler(), 1e-3, 300)
    for w in range(3):
        alone, _ = batch.world_builder(w)
        system = alone.build()
        system.run(pd.SymplecticEuler(), 1e-3, 300)
        np.testing.assert_array_equal(batch.positions(w), system.positions())
        np.testing.assert_array_equal(batch.velocities(w), system.velocities())


def test_a_batch_takes_still_shapes_and_keeps_particles_outside():
    b = _scene()
    b.add_sphere((0.0, 0.0, 0.0), 0.5, restitution=0.0)
    b.add_box((0.3, 0.0, 0.0), (0.2, 0.6, 0.2), restitution=0.0)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.0)
    batch = pd.Batch(b, worlds=2, vary={"gravity": GRAVITY[:2]})
    batch.run(pd.SymplecticEuler(), 1e-3, 400)
    for w in range(2):
        x = batch.positions(w)
        assert np.linalg.norm(x[0]) >= 0.5 - 1e-5  # resting on the sphere's top
        assert x[1, 1] >= 0.6 - 1e-5  # on the box's top
