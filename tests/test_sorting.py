"""particledyn.sorting.unique against NumPy's np.unique (the oracle), on the arrays the build paths pass."""

import numpy as np
import pytest

from particledyn.sorting import unique


@pytest.mark.parametrize("n, high", [(0, 5), (1, 5), (2, 1), (1000, 7), (5000, 1 << 40), (3000, -1)])
def test_unique_matches_numpy(n, high):
    rng = np.random.default_rng(n)
    keys = rng.integers(-50, 50, n) if high < 0 else rng.integers(0, high, n)
    got = unique(keys)
    want = np.unique(keys)
    assert got.dtype == want.dtype and np.array_equal(got, want)


def test_unique_leaves_its_input_alone():
    keys = np.array([5, 1, 5, 3, 1], dtype=np.int64)
    unique(keys)
    assert keys.tolist() == [5, 1, 5, 3, 1]
