"""The reference path's watchdog (particledyn/watchdog.py): a blow-up inside ``solver.step`` raises
InstabilityError naming its step, time and particle. The fast path's is held to it in
tests/test_fastpath_watchdog.py."""

import pytest

import particledyn as pd
from reference import oscillator


def test_blow_up_raises_instability_error():
    system = oscillator(k=1e6, m=1e-3)
    system.check_stability = False  # past the limit on purpose: the watchdog must stop it
    solver = pd.Euler()
    with pytest.raises(pd.InstabilityError) as info:
        for _ in range(2000):
            solver.step(system, 1e-2)
    e = info.value
    assert e.particle == 1 and e.step > 0 and e.time == pytest.approx(e.step * 1e-2)
    assert f"step {e.step}" in str(e) and "particle 1" in str(e)
