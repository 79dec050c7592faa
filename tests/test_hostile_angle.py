"""An angle spring whose arm has zero length when its rest angle is measured: a SceneError naming
it (the rest angle used to be 0 in silence, and the stability estimate 2.8e12 rad/s)."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.forces.angle import angles_of


@pytest.mark.parametrize("positions,other", [([[0, 0, 0], [0, 0, 0], [1, 0, 0]], 0),
                                             ([[1, 0, 0], [0, 0, 0], [0, 0, 0]], 2)])
def test_a_rest_angle_of_a_zero_arm_is_refused(positions, other):
    b = pd.Builder()
    b.add_particles(np.array(positions, dtype=float))
    b.add_angle_springs([0], [1], [2], 1.0)
    with pytest.raises(pd.SceneError, match=rf"angle spring 0 \(0, 1, 2\): particle {other} is at the vertex 1's "
                                            r"position, so its rest angle is undefined"):
        b.build()


def test_a_given_rest_angle_and_distinct_particles_build():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    b.add_angle_springs([0], [1], [2], 1.0, rest_angle=[np.pi])  # given: nothing measured
    b.build()
    b = pd.Builder()
    x = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1e-30, 0.0]])  # tiny but non-zero arms
    b.add_particles(x)
    b.add_angle_springs([0], [1], [2], 1.0)
    system = b.build(precision="float64")
    rest = [f for f in system.forces if type(f).__name__ == "AngleSprings"][0].rest_angle
    np.testing.assert_allclose(rest, angles_of(x, np.array([[0, 1, 2]])))
    np.testing.assert_allclose(rest, [np.pi / 2])


def test_the_second_block_of_angle_springs_is_named_by_its_global_index():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0], [2.0, 1.0, 0.0]]))
    b.add_angle_springs([0], [1], [2], 1.0)
    b.add_angle_springs([1, 1], [2, 3], [3, 0], 1.0)  # the first measures fine; (1, 2, 3) has 3 on the vertex
    with pytest.raises(pd.SceneError, match=r"angle spring 1 \(1, 2, 3\): particle 3 is at the vertex 2's"):
        b.build()
