"""A batch world whose free particle is so far from the origin that float32 loses its step: the solo
``system.run`` refuses such a scene before its first step (``validate.step_resolution``), but
``Batch.run`` had no such check, so the world ran with its particle standing still (x = 1e7 m at 1 m/s:
x + v dt rounded back to x at every step), in silence, whether the template or a ``vary["x0"]`` put
it there, or gravity moved it from rest. Now ``Batch.run`` refuses it by the same check, naming the
world and the particle, before any world steps; near worlds, float64 and a world whose far particle
is nailed still run (the oracle: the solo system's refusal, and the closed-form motion)."""

import numpy as np
import pytest

import particledyn as pd


def pair(gravity=None):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=1.0)
    b.add_particle((1.0, 0.0, 0.0), mass=1.0)
    if gravity is not None:
        b.add_force(pd.Gravity(gravity))
    return b


FAR = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [1e7, 0, 0]]], dtype=float)
MOVING = np.tile([[1.0, 0.0, 0.0]], (3, 2, 1))


def test_the_solo_system_refuses_the_same_state():
    b = pd.Builder()
    b.add_particle((1e7, 0.0, 0.0), mass=1.0, velocity=(1.0, 0.0, 0.0))
    with pytest.raises(pd.SceneError, match=r"particle 0 is at x = 1e\+07 m, where float32 resolves only 1 m"):
        b.build(device="cpu").run(pd.Verlet(), 1e-3, 10)


def test_a_far_world_of_the_template_is_refused():
    b = pd.Builder()
    b.add_particle((1e7, 0.0, 0.0), mass=1.0, velocity=(1.0, 0.0, 0.0))
    batch = pd.Batch(b, 2, device="cpu")
    with pytest.raises(pd.SceneError, match=r"^run: world 0: particle 0 is at x = 1e\+07 m, where float32 resolves "
                                            r"only 1 m.*dt = 0\.001 s\): x \+ v dt rounds to x"):
        batch.run(pd.Verlet(), 1e-3, 10)
    assert batch.step_counts().tolist() == [0, 0]


def test_a_far_world_of_vary_x0_is_named():
    batch = pd.Batch(pair(), 3, device="cpu", vary={"x0": FAR, "v0": MOVING})
    with pytest.raises(pd.SceneError, match=r"^run: world 2: particle 1 is at x = 1e\+07 m"):
        batch.run(pd.Verlet(), 1e-3, 10)
    assert batch.step_counts().tolist() == [0, 0, 0]


def test_a_far_world_at_rest_under_gravity_is_refused():
    batch = pd.Batch(pair((-9.81, 0.0, 0.0)), 3, device="cpu", vary={"x0": FAR})
    with pytest.raises(pd.SceneError, match=r"run: world 2: particle 1 .*after one step of gravity, dt = 0\.01 s"):
        batch.run(pd.Verlet(), 1e-2, 10)


def test_each_world_s_own_dt_is_checked():
    x0 = np.tile(FAR[2], (2, 1, 1))
    batch = pd.Batch(pair(), 2, device="cpu", vary={"x0": x0, "v0": MOVING[:2], "dt": [2.0, 1e-3]})
    with pytest.raises(pd.SceneError, match=r"run: world 1: particle 1 .*dt = 0\.001 s"):
        batch.run(pd.Verlet(), None, 3)


def test_near_worlds_float64_and_a_nailed_far_particle_run():
    near = pd.Batch(pair(), 3, device="cpu", vary={"v0": MOVING})
    near.run(pd.Verlet(), 1e-3, 10)
    assert np.allclose(near.positions()[:, 1, 0], 1.0 + 10 * 1e-3)
    wide = pd.Batch(pair(), 3, device="cpu", precision="float64", vary={"x0": FAR, "v0": MOVING})
    wide.run(pd.Verlet(), 1e-3, 10)
    assert wide.positions(2)[1, 0] == pytest.approx(1e7 + 10 * 1e-3, abs=1e-6)  # x0 + v t
    b = pair((0.0, -9.81, 0.0))
    b.nail([1])
    nailed = pd.Batch(b, 3, device="cpu", vary={"x0": FAR})
    nailed.run(pd.Verlet(), 1e-2, 3)
    assert nailed.positions(2)[1, 0] == 1e7


def test_a_set_is_checked_again():
    batch = pd.Batch(pair(), 3, device="cpu", vary={"x0": np.tile(FAR[0], (3, 1, 1)), "v0": MOVING})
    batch.run(pd.Verlet(), 1e-3, 2)
    batch.set("x0", FAR)
    batch.reset(np.ones(3, dtype=bool))
    with pytest.raises(pd.SceneError, match=r"run: world 2: particle 1"):
        batch.run(pd.Verlet(), 1e-3, 2)
