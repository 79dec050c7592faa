"""Hostile round 7: the interactive sandbox (``particledyn interact``) runs with its stability check
off, so a particle created far out (x = 1e7 m, where float32 numbers are 1 m apart) with a velocity
of 1 m/s was accepted and never moved (x + v dt rounded back to x; the closed form: 1 m in 1 s). It
is now refused by the call, naming the particle and the resolution, with nothing changed."""

import numpy as np
import pytest

from particledyn import SceneError
from particledyn.sandbox import Sandbox


def test_a_particle_whose_step_rounds_away_is_refused_and_nothing_changes():
    sb = Sandbox()
    sb.create(0.5, 0.5)
    with pytest.raises(SceneError, match=r"^create: particle 1 is at x = 1e\+07 m, where float32 resolves only 1 m, "
                                         r"more than a step moves it along x"):
        sb.create(1e7, 0.0, 1.0, 0.0)
    assert sb.particle_count == 1
    far = Sandbox(precision="float64", gravity=0.0, drag=0.0, floor=None)  # float64: it moves as the closed form
    far.create(1e7, 0.5, 1.0, 0.0)
    for _ in range(60):
        far.step_frame()
    assert far.system.positions()[0, 0] - 1e7 == pytest.approx(1.0, rel=1e-3)
    sb.create(1e7, 0.5)  # at rest there: it falls along y, where float32 resolves it
    sb.step_frame()
    assert np.isfinite(sb.system.positions()).all()

