"""forces.springs.parameter_classes: the run-by-run classification equals NumPy's np.unique over the
rows (the oracle) for columns with few runs (a builder's families), many runs and none."""

import numpy as np
import pytest

from particledyn.forces.springs import parameter_classes


def _oracle(*columns):
    table, inverse = np.unique(np.stack(columns, axis=1), axis=0, return_inverse=True)
    return table, inverse.reshape(-1)


@pytest.mark.parametrize("runs", ["families", "random", "single"])
def test_classes_match_numpy_rows(runs):
    rng = np.random.default_rng(7)
    if runs == "families":  # three families of 500 springs, each with one (ks, kd, rest)
        cols = [np.repeat(rng.random(3), 500) for _ in range(3)]
        cols[2][:500] = cols[2][600]  # a value shared across families
    elif runs == "random":
        cols = [rng.choice([1.0, 2.0, 3.0], 2000) for _ in range(3)]
    else:
        cols = [np.full(1, 4.0)] * 3
    table, cls = parameter_classes(*cols)
    want_table, want_cls = _oracle(*cols)
    assert np.array_equal(table, want_table)
    assert cls.dtype == np.int32 and np.array_equal(cls, want_cls)
