"""Hostile round 5: ``Sandbox.attach_many`` with uint64 indices named 2**64 - 1 as particle -1
(cast to int64 before the check)."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.sandbox import Sandbox


def test_a_huge_unsigned_index_is_named_as_given():
    s = Sandbox()
    s.create_many([[0.0, 1.0], [1.0, 1.0]])
    with pytest.raises(pd.SceneError, match=r"attach: particle 18446744073709551615 does not exist \(particle_count = 2\)"):
        s.attach_many(np.array([[0, 2**64 - 1]], dtype=np.uint64))
    assert s.spring_count == 0
    assert list(s.attach_many(np.array([[0, 1]], dtype=np.uint64))) == [0]
    assert s.state()["springs"] == [[0, 1]]
