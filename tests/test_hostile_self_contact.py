"""Self-contact's list capacity beyond what its int32-indexed lists hold: a SceneError naming it,
before anything is allocated (was Warp's ValueError about array shapes)."""

import pytest

import particledyn as pd


def cloth(capacity):
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.1)
    b.self_contact(0.01, capacity=capacity)
    return b


def test_a_capacity_beyond_the_int32_lists_is_a_scene_error():
    with pytest.raises(pd.SceneError, match=r"self_contact: capacity 1000000000000 x 16 particles = "
                                            r"16,000,000,000,000 partner slots, beyond the 2,147,483,647 the lists "
                                            r"index: give capacity <= 134217727"):
        cloth(10**12).build()


def test_a_capacity_just_beyond_the_limit_is_refused():
    with pytest.raises(pd.SceneError, match="partner slots"):
        cloth(134217728).build()  # 16 x 134217728 = 2^31


def test_the_default_capacity_builds():
    system = cloth(24).build()
    system.run(pd.SymplecticEuler(), 1e-3, 2)
