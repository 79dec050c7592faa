"""NumPy masked arrays with masked entries. ``np.asarray`` drops the mask, so the values under it
(whatever the array holds there, often a fill or stale value) were used as given, in silence: a
position row masked out placed its particle at the hidden coordinates, a masked stiffness or index was
built in. Now an array with a masked entry is refused by name (fill it first: ``a.filled(value)``); a
masked array without masked entries passes as its data."""

import numpy as np
import pytest

import particledyn as pd


def two():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1, 0, 0), mass=1.0)
    return b


M = np.ma.masked_array


@pytest.mark.parametrize("call,match", [
    (lambda: pd.Builder().add_particles(M([[0, 0, 0], [1, 0, 0]], mask=[[0, 0, 0], [1, 0, 0]])),
     r"add_particles: positions has masked entries"),
    (lambda: pd.Builder().add_particle(M([0.0, 1.0, 2.0], mask=[0, 1, 0]), mass=1.0),
     r"add_particle: position has masked entries"),
    (lambda: two().add_springs([0], [1], M([5.0], mask=[1])), r"add_springs: stiffness has masked entries"),
    (lambda: two().add_springs(M([0], mask=[1]), [1], 5.0), r"add_springs: i has masked entries"),
    (lambda: two().nail(M([0, 1], mask=[0, 1])), r"nail has masked entries"),
    (lambda: pd.Gravity(M([0.0, -9.81, 0.0], mask=[0, 1, 0])), r"has masked entries"),
])
def test_an_array_with_masked_entries_is_refused(call, match):
    with pytest.raises(pd.SceneError, match=match):
        call()


def test_a_masked_array_without_masked_entries_passes():
    b = pd.Builder()
    b.add_particles(M([[0, 0, 0], [1, 0, 0]], mask=False), masses=1.0)
    b.add_springs(M([0], mask=False), [1], M([5.0], mask=False))
    s = b.build()
    assert s.get_state().numpy()[:6].tolist() == [0, 0, 0, 1, 0, 0]
