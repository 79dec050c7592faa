"""Index lists mixing NumPy's signed integers with ``np.uint64`` (``[np.int64(0), np.uint64(1)]``, as
when indices from ``np.flatnonzero`` meet ones from a uint64 table). NumPy has no integer type for both
and makes the list float64, so a list of integers was refused as ``j must be integers, got 1.0`` (naming
a float the user never gave). Now such a list is read as the integers it holds (each within int64;
beyond it, refused by name), and a real float in a list is still refused."""

import numpy as np
import pytest

import particledyn as pd


def two():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1, 0, 0), mass=1.0)
    return b


def test_mixed_signed_and_unsigned_integers_are_indices():
    b = two()
    assert b.add_springs([np.int64(0)], [np.uint64(1)], 5.0).tolist() == [0]
    assert b.add_springs([0, np.int8(1)], [np.uint64(1), np.uint64(0)], 5.0).tolist() == [1, 2]
    b.nail([np.int64(0), np.uint64(1)])
    assert b.spring_count == 3
    b.build()


@pytest.mark.parametrize("values,match", [
    ([np.int64(0), np.uint64(2**63)], r"nail are beyond the 64-bit integer range"),
    ([np.int64(0), 1.0], r"nail must be integers, got 1.0"),
    ([np.uint64(0), 1.5], r"nail must be integers, got 1.5"),
])
def test_floats_and_values_beyond_int64_are_still_refused(values, match):
    with pytest.raises(pd.SceneError, match=match):
        two().nail(values)
