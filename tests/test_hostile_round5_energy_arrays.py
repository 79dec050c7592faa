"""Hostile round 5: ``system.kinetic_energy(v)`` / ``potential_energy(x)`` with a shorter array
read it beyond its end (an energy of other memory, in silence); a NumPy array or another dtype was
Warp's RuntimeError."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


def _system():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 1.0, 0.0], [1.0, 2.0, 0.0], [2.0, 3.0, 0.0]]), np.zeros((3, 3)), np.full(3, 2.0))
    b.add_force(pd.Gravity((0.0, -10.0, 0.0)))
    return b.build(device="cpu")


@pytest.mark.parametrize("method, arg", [("kinetic_energy", "v"), ("potential_energy", "x")])
@pytest.mark.parametrize("bad, words", [
    (lambda: wp.ones(2, dtype=wp.vec3), r"got vec3f\[2\] on cpu"),
    (lambda: wp.ones(3, dtype=wp.vec3d), r"got vec3d\[3\] on cpu"),
    (lambda: np.ones((3, 3), dtype=np.float32), "got ndarray"),
])
def test_wrong_arrays_are_refused(method, arg, bad, words):
    with pytest.raises(pd.SceneError, match=rf"{method}: {arg}: expected a Warp array of vec3f, shape \[3\].*{words}"):
        getattr(_system(), method)(bad())


def test_the_right_arrays_give_the_energies():
    s = _system()
    ones = wp.ones(3, dtype=wp.vec3)
    assert s.kinetic_energy(ones) == pytest.approx(3 * 0.5 * 2.0 * 3.0)  # |v|^2 = 3
    assert s.potential_energy(ones) == pytest.approx(3 * 2.0 * 10.0 * 1.0)  # m g y at y = 1
