"""Empty element blocks: ``add_springs([], [], k)`` and ``add_angle_springs([], [], [], k)`` add
nothing (they used to raise NumPy's "cannot reshape array of size 0", and an empty angle block
made a force of no elements whose step failed with an AttributeError)."""

import numpy as np

import particledyn as pd


def _pair():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [0.12, 0.0, 0.0], [0.0, 0.1, 0.0]]))
    b.add_springs([0, 1], [1, 2], 50.0, rest_length=0.1)
    return b


def test_empty_blocks_add_nothing_and_the_run_is_unchanged():
    plain, padded = _pair(), _pair()
    got = padded.add_springs([], [], 10.0)
    assert isinstance(got, np.ndarray) and got.size == 0
    assert padded.add_springs(np.array([], dtype=np.int64), np.array([], dtype=np.int64), 10.0,
                              rest_length=[]).size == 0
    padded.add_angle_springs([], [], [], 1.0)
    padded.add_springs([0], [2], 50.0)  # numbered after the empty blocks as without them
    plain.add_springs([0], [2], 50.0)
    runs = []
    for b in (plain, padded):
        s = b.build(device="cpu")
        assert [type(f).__name__ for f in s.forces] == [type(f).__name__ for f in plain.build(device="cpu").forces]
        s.run(pd.SymplecticEuler(), 1e-3, 5)
        runs.append(s.positions())
    assert np.array_equal(runs[0], runs[1])  # bit for bit: the empty blocks changed nothing
    assert not np.array_equal(runs[0], _pair().build(device="cpu").positions())  # (the springs moved it)


def test_only_empty_blocks_build_a_force_free_system_that_runs():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
                    velocities=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    b.add_springs([], [], 10.0)
    b.add_angle_springs([], [], [], 1.0)
    s = b.build(device="cpu")
    assert s.forces == []
    s.run(pd.SymplecticEuler(), 0.25, 4)  # free flight: x = x0 + v t
    assert np.allclose(s.positions()[0], [1.0, 0.0, 0.0])
