"""NumPy's ``timedelta64`` where a number, count or index goes. NumPy makes ``np.timedelta64`` a
subclass of ``np.signedinteger``, so the builder's integer checks took it: ``add_cloth_grid(
np.timedelta64(3), 3, ...)`` built a 3 x 3 grid (a duration as a count, in silence), and a mass, a
stiffness or a spring's particle index given as one was a TypeError from ``float()`` / ``int()``
(``float() argument must be ... not 'datetime.timedelta'``), not a SceneError. Now a timedelta64 (or a
datetime64) is refused by name as the wrong type, as a string is."""

import numpy as np
import pytest

import particledyn as pd
from hostile import two_particles

TD = np.timedelta64(3, "s")


@pytest.mark.parametrize("call,match", [
    (lambda: pd.Builder().add_cloth_grid(TD, 3, spacing=0.1), r"cloth grid nx must be an integer, got"),
    (lambda: pd.Builder().add_cloth_grid(3, np.timedelta64(3), spacing=0.1), r"cloth grid ny must be an integer"),
    (lambda: pd.Builder().add_particle((0, 0, 0), mass=TD), r"add_particle: mass must be a number, got"),
    (lambda: two_particles().add_spring(0, 1, TD), r"add_spring: stiffness must be a number, got"),
    (lambda: two_particles().add_spring(np.timedelta64(0, "s"), 1, 5.0), r"add_spring: i must be an integer, got"),
    (lambda: two_particles().add_spring(0, 1, 5.0, rest_length=TD), r"add_spring: rest_length must be a number"),
    (lambda: two_particles().nail(np.timedelta64(0, "s")), r"nail must be integers, got"),
    (lambda: pd.Batch(two_particles(), np.timedelta64(2)), r"worlds must be an integer >= 1, got"),
    (lambda: pd.Drag(TD), r"must be a number, got"),
])
def test_a_timedelta_is_refused_by_name(call, match):
    with pytest.raises(pd.SceneError, match=match):
        call()


def test_numpy_integers_and_floats_still_pass():
    b = pd.Builder()
    assert b.add_cloth_grid(np.int64(3), np.uint8(2), spacing=np.float32(0.1)).shape == (2, 3)
    c = two_particles()
    assert c.add_spring(np.int32(0), np.uint64(1), np.float64(5.0)) == 0
