"""The sandbox's refusals of a NumPy number showed its repr: ``create: mass of particle 0 must be > 0,
got np.float64(0.0)`` (the masses are a float64 array, so every create_many refusal said so; a NumPy
scalar passed to ``create`` too). A message shows the number as Python writes it: ``got 0.0``."""

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.parametrize("call,says", [
    (lambda s: s.create_many([[0.0, 0.0]], masses=[0.0]), "create: mass of particle 0 must be > 0, got 0.0"),
    (lambda s: s.create_many([[0.0, 0.0]], masses=np.float32(-1)), "create: mass of particle 0 must be > 0, got -1.0"),
    (lambda s: s.create_many([[0.0, 0.0], [1.0, 1.0]], masses=[1.0, np.nan]), "create: masses: item 1 is not finite (nan)"),
    (lambda s: s.create_many([[np.inf, 0.0]]), "create: points: item 0 is not finite (inf)"),
    (lambda s: s.create(0.0, 0.0, mass=np.float64(0.0)), "create: mass must be > 0, got 0.0"),
    (lambda s: s.create(0.0, 0.0, mass=np.float64(np.nan)), "create: mass must be finite, got nan"),
    (lambda s: s.create(0.0, 0.0, vx=np.float32(np.inf)), "create: vx must be finite, got inf"),
])
def test_a_numpy_number_is_shown_as_a_number(call, says):
    sandbox = pd.Sandbox(device="cpu")
    with pytest.raises(pd.SceneError) as refused:
        call(sandbox)
    assert str(refused.value) == says
    assert "np." not in str(refused.value)
    assert sandbox.particle_count == 0  # nothing created
