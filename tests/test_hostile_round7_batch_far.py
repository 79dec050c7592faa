"""Hostile round 7: a batch's per-world initial positions (``vary={"x0": ...}``, ``Batch.set("x0",
...)``) were checked for range only: a world placed so far from the origin that float32 cannot
resolve the scene's springs (a cloth of 0.1 m springs at 1100 m, which ``Builder.build`` refuses)
ran in silence, its springs' lengths rounded to 1 mm. Such a world is now refused as the build
refuses the scene, naming the world and the particle; the oracle is the builder's own check of the
same positions."""

import numpy as np
import pytest

import particledyn as pd


def _cloth(origin=(0.0, 0.0, 0.0)):
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.1, origin=origin, stiffness=10.0)
    return b


def _offset_worlds(offsets):
    x = _cloth().build().positions().astype(np.float64)
    return np.stack([x + np.array([d, 0.0, 0.0]) for d in offsets])


def test_the_builder_draws_the_line_between_1000_and_1100_m():
    _cloth((1000.0, 0.0, 0.0)).build()
    with pytest.raises(pd.SceneError, match="from the origin"):
        _cloth((1100.0, 0.0, 0.0)).build()


def test_a_world_beyond_it_is_refused_by_name():
    with pytest.raises(pd.SceneError, match=r"^vary 'x0': world 2: particle 3 is 1\.1e\+03 m from the origin, where "
                                            r"float32 resolves only"):
        pd.Batch(_cloth(), 3, {"x0": _offset_worlds([0.0, 1000.0 - 0.3, 1100.0 - 0.3])})
    batch = pd.Batch(_cloth(), 2, {"x0": _offset_worlds([0.0, 1000.0 - 0.3])})  # within: runs
    with pytest.raises(pd.SceneError, match="^vary 'x0': world 1: particle 3"):
        batch.set("x0", _offset_worlds([0.0, 1100.0 - 0.3]))
    pd.Batch(_cloth(), 2, {"x0": _offset_worlds([0.0, 1100.0])}, precision="float64")  # float64 resolves it


def test_over_devices_the_world_is_the_batchs():
    with pytest.raises(pd.SceneError, match=r"^vary 'x0': world 3: particle 3"):
        pd.Batch(_cloth(), 4, {"x0": _offset_worlds([0.0, 0.0, 0.0, 1100.0 - 0.3])}, devices=["cpu", "cpu"])
    batch = pd.Batch(_cloth(), 4, {"x0": _offset_worlds([0.0] * 4)}, devices=["cpu", "cpu"])
    with pytest.raises(pd.SceneError, match=r"^vary 'x0': world 2: particle 3"):
        batch.set("x0", _offset_worlds([0.0, 0.0, 1100.0 - 0.3, 0.0]))
