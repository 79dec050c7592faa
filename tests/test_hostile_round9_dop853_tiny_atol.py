"""DOP853 with an atol so small that a norm of the starting step's estimate overflows (float64, atol =
1e-200: |f| / atol ~ 1e201, squared past float64's range). Hairer's trial step h0 = 0.01 |y| / |f| came
out 0, and the next norm's division by h0 was a ZeroDivisionError: ``particledyn run rope --solver
dop853 --precision float64 --atol 1e-200`` was an internal error, ``system.run`` and ``Batch.run`` a
traceback. Now an overflowed norm falls back to Hairer's 1e-6 s trial step; the run goes on, and the
tolerance that cannot be met is reported as such (as RK45 reports it)."""

import pytest

import particledyn as pd
from hostile import one_error_line, small_cloth
from particledyn.cli import main


@pytest.mark.parametrize("atol", [1e-200, 1e-320])
def test_the_solo_solver_reports_the_tolerance_it_cannot_meet(atol):
    system = small_cloth().build(device="cpu", precision="float64")
    with pytest.raises(pd.InstabilityError, match=r"dop853: could not meet rtol=1e-06, atol=.*loosen the tolerances"):
        system.run(pd.DOP853(atol=atol), 1e-3, 2)
    assert system.step_count == 0


def test_each_world_of_a_batch_holds_its_failure():
    batch = pd.Batch(small_cloth(), 2, device="cpu", precision="float64")
    batch.run(pd.DOP853(atol=1e-200), 1e-3, 2)
    for w in range(2):
        assert "could not meet rtol=1e-06, atol=1e-200" in str(batch.failure(w))


def test_the_command_line_says_one_line(capsys):
    status = main(["run", "rope", "--steps", "3", "--precision", "float64", "--solver", "dop853", "--atol", "1e-200",
                   "--quiet"])
    assert status != 0
    assert "dop853: could not meet rtol=1e-06, atol=1e-200" in one_error_line(capsys)


def test_the_first_step_of_finite_norms_is_hairers():
    from particledyn.solvers.dop853 import first_size, first_trial

    # h0 = 0.01 d0 / d1, h1 = (0.01 / max(d1, d2))^(1/8), h = min(100 h0, h1, interval)
    h0 = first_trial(2.0, 400.0, 1.0)
    assert h0 == 0.01 * 2.0 / 400.0
    assert first_size(h0, 400.0, 1e4, 1.0, 7) == min(100 * h0, (0.01 / 1e4) ** 0.125, 1.0)
    assert first_trial(1e-6, 3.0, 1.0) == 1e-6  # (a tiny norm)
    assert first_trial(5.0, float("inf"), 1e-3) == 1e-6 and first_size(1e-6, float("inf"), float("inf"), 1e-3, 7) == 1e-6
