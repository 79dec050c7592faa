"""``particledyn run rope --duration 1e-300`` (or any duration under half the run's step): the step count
was ``max(1, round(duration / dt))``, so the run took one whole step and simulated dt = 0.0005 s, 1e296
times the time asked, saying so only in its summary; ``sweep --duration 1e-300`` likewise. Now such a
duration is refused in one line, naming the step, before any work; a duration of half a step or more
runs its rounded count of steps, as before (the oracle: steps = round(duration / dt))."""

import pytest

from hostile import one_error_line
from particledyn.cli import main


@pytest.mark.parametrize("argv,says", [
    (["run", "rope", "--duration", "1e-300"], "--duration 1e-300 s is under half a step (dt = 0.0005 s): a run "
                                              "takes whole steps; give a duration of at least 0.0005 s or a smaller --dt"),
    (["run", "rope", "--duration", "0.0002"], "--duration 0.0002 s is under half a step (dt = 0.0005 s)"),
    (["run", "rope", "--dt", "1e-3", "--duration", "4e-4"], "--duration 0.0004 s is under half a step (dt = 0.001 s)"),
])
def test_a_duration_under_half_a_step_is_refused(argv, says, capsys):
    assert main([*argv, "--quiet"]) == 2
    assert says in one_error_line(capsys)


def test_the_sweep_refuses_it_too(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "rope", "--worlds", "2", "--vary", "drag=1:2", "--duration", "1e-300", "--out", str(out),
                 "--quiet"]) == 2
    assert "--duration 1e-300 s is under half a step" in one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("duration,steps", [("0.0003", 1), ("0.0005", 1), ("0.0012", 2), ("0.0013", 3)])
def test_half_a_step_or_more_runs_its_rounded_count(duration, steps, capsys):
    assert main(["run", "rope", "--duration", duration]) == 0
    assert f"steps            {steps}\n" in capsys.readouterr().out  # round(duration / 0.0005 s)
