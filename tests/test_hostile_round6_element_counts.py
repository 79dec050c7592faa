"""Hostile round 6: n-ary elements (angle springs: 3 index slots each) had no int32 count check
before their arrays were made (the particles and springs had one, round 4). The limit is lowered
to a few dozen slots, so that no test allocates much even if the check regressed."""

import numpy as np
import pytest

import particledyn as pd
from particledyn import validate


@pytest.fixture
def small_limit(monkeypatch):
    monkeypatch.setattr(validate, "MAX_SLOTS", 30)  # 10 angle springs


def test_the_builder_refuses_angle_springs_beyond_the_limit(small_limit):
    b = pd.Builder()
    b.add_particles(np.arange(36.0).reshape(12, 3) * [1, 0, 0] + [0, 0, 0])
    i = np.arange(10)
    b.add_angle_springs(i, i + 1, i + 2, 1.0, rest_angle=np.full(10, np.pi))  # at the limit: taken
    with pytest.raises(pd.SceneError, match=r"add_angle_springs: 1 angle springs: 11 angle springs, "
                                            r"more than the 10 a system holds .*3 index slots"):
        b.add_angle_springs([0], [1], [2], 1.0, rest_angle=[np.pi])
    assert sum(len(c[0]) for c in b._angle) == 10


def test_the_force_refuses_a_table_beyond_the_limit(small_limit):
    e = np.stack([np.arange(11), np.arange(11) + 1, np.arange(11) + 2], axis=1)
    with pytest.raises(pd.SceneError, match=r"angle springs: elems: 11 angle springs, more than the 10"):
        pd.AngleSprings(e, np.ones(11), np.zeros(11), np.full(11, np.pi))
    assert pd.AngleSprings(e[:10], np.ones(10), np.zeros(10), np.full(10, np.pi)).count == 10


def test_the_real_limit_is_warps_int32_rule():
    assert validate.MAX_SLOTS == 2**31 - 1
    assert validate.MAX_SLOTS // 2 == validate.MAX_SPRINGS
