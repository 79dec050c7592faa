"""Hostile round 7: the interactive sandbox (``particledyn interact``) runs with its stability check
off, so (1) a particle created far out (x = 1e7 m, where float32 numbers are 1 m apart) with a
velocity of 1 m/s was accepted and never moved (x + v dt rounded back to x; the closed form: 1 m in
1 s), and (2) a drag to a cursor beyond ``system.blowup_limit`` (x = 1e30 m through the JSON API)
threw the particle there with the mouse spring, a blow-up whose advice was "reduce dt". Both are now
refused by the call, naming the value, with nothing changed."""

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


def test_a_drag_beyond_the_blowup_limit_is_refused():
    sb = Sandbox()
    sb.create(0.5, 0.5)
    with pytest.raises(SceneError, match=r"^drag: the cursor \(1e\+30, 0\) is beyond system\.blowup_limit = 1e\+12 m"):
        sb.drag(0, 1e30, 0.0)
    sb.step_frame()  # nothing is dragged: no blow-up
    assert np.isfinite(sb.system.positions()).all() and sb.system.positions()[0, 0] == pytest.approx(0.5, abs=1e-3)
    sb.drag(0, 1.0, 0.5)
    sb.step_frame()
