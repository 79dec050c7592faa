"""``system.blowup_limit`` beyond the system's precision (1e39 on a float32 system). The watchdog's kernels
take the limit in the system's scalar type, where 1e39 is inf, and their criterion ``|x| <= limit`` holds
for x = inf: a state that overflowed to inf passed the watchdog, and the run ended with infinite
positions, in silence. Now such a limit is refused by name where it is set; the largest the precision
holds (and any limit in float64) still catches an infinite state."""

import numpy as np
import pytest

import particledyn as pd


def overflowing(precision):
    """A particle pushed past float32's range within a few 1 s steps."""
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0, velocity=(1e38, 0, 0))
    b.add_force(pd.Gravity((3e38, 0, 0)))
    return b.build(device="cpu", precision=precision)


def test_a_limit_beyond_float32_is_refused_by_name():
    system = overflowing("float32")
    with pytest.raises(pd.SceneError, match=r"blowup_limit 1e\+39, beyond float32's range \(\|value\| <= 3\.4e\+38\)"):
        system.blowup_limit = 1e39
    assert system.blowup_limit == 1e12  # unchanged


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "reference"])
def test_the_largest_float32_limit_still_catches_inf(fast):
    system = overflowing("float32")
    system.blowup_limit = float(np.finfo(np.float32).max)
    system.check_stability = False
    solver = pd.SymplecticEuler()
    with pytest.raises(pd.InstabilityError, match=r"particle 0 has (position|velocity) component inf"):
        if fast:
            system.run(solver, 1.0, 5)
        else:
            for _ in range(5):
                solver.step(system, 1.0)
                system.check_finite()
    assert np.isfinite(system.positions()).all()  # the last good state


def test_float64_takes_the_same_limit():
    system = overflowing("float64")
    system.blowup_limit = 1e40
    system.run(pd.SymplecticEuler(), 1.0, 2)
    # symplectic Euler: v_k = v0 + k g dt, x_k = x_(k-1) + v_k dt
    assert system.positions()[0, 0] == pytest.approx(4e38 + 7e38) and system.blowup_limit == 1e40
