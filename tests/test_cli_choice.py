"""``particledyn run`` shows the scene and its choice (solver, dt, steps) on stderr before step 1,
also when stdout is redirected, and one estimate of the wall time once the steps after the first
(which includes compiling) are timed; ``--quiet`` shows neither."""

import os
import re
import subprocess
import sys
from pathlib import Path

import particledyn.cli.summary as summary
from particledyn.cli import main
from particledyn.system import ParticleSystem

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")
ESTIMATE = re.compile(r"about (\S+) (ms|s|min|h) of wall time to go \((\S+) (ms|s|min|h) a step, measured over "
                      r"([\d,]+) steps? after the first\)")


def _seconds(value: str, unit: str) -> float:
    return float(value) * {"ms": 1e-3, "s": 1.0, "min": 60.0, "h": 3600.0}[unit]


def _stderr_at_first_step(monkeypatch, capsys):
    """What stderr held when ``system.run`` was first called (the run's step 1)."""
    seen = []
    original = ParticleSystem.run

    def run(self, *args, **kwargs):
        if not seen:
            seen.append(capsys.readouterr().err)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ParticleSystem, "run", run)
    return seen


def test_the_scene_and_the_choice_come_before_step_1(monkeypatch, capsys):
    seen = _stderr_at_first_step(monkeypatch, capsys)
    assert main(["run", "rope", "--size", "4", "--steps", "7", "--dt", "2e-4"]) == 0
    lines = seen[0].splitlines()
    assert lines[0] == "particledyn run: rope: 4 particles, cpu, float32", lines
    assert lines[1].startswith("particledyn run: verlet, dt = 0.0002 s, 7 steps (0.0014 s simulated)"), lines
    out = capsys.readouterr().out
    assert "verlet, dt = 0.0002 s" in out  # the summary agrees with what was announced


def test_a_choice_the_tool_made_is_shown_with_its_reason(monkeypatch, capsys):
    import types

    import particledyn as pd
    import particledyn.scenes as scenes

    def choose(scene, system, solver=None, dt=None, **options):
        return types.SimpleNamespace(solver=pd.SymplecticEuler(), dt=2.5e-4, reason="a test's reason")

    monkeypatch.setattr(scenes, "choose", choose, raising=False)
    seen = _stderr_at_first_step(monkeypatch, capsys)
    assert main(["run", "rope", "--size", "4", "--steps", "1"]) == 0
    assert "particledyn run: symplectic-euler, dt = 0.00025 s, 1 step (0.00025 s simulated); a test's reason" in seen[0]


def test_an_estimate_of_the_wall_time_after_the_first_timed_steps(monkeypatch, capsys):
    monkeypatch.setattr(summary, "ESTIMATE_AFTER_SECONDS", 0.0)  # estimate at the first chance
    steps = 400
    assert main(["run", "rope", "--size", "4", "--steps", str(steps), "--dt", "1e-4"]) == 0
    err = capsys.readouterr().err
    found = [ESTIMATE.search(line) for line in err.splitlines()]
    found = [m for m in found if m]
    assert len(found) == 1, err
    m = found[0]
    left, per_step, measured = _seconds(m[1], m[2]), _seconds(m[3], m[4]), int(m[5].replace(",", ""))
    assert 1 <= measured < steps - 1
    # the estimate is the measured rate times the steps still to go (rounded to 3 digits when printed)
    assert abs(left - per_step * (steps - 1 - measured)) <= 0.01 * left + 1e-3 * per_step, (left, per_step, measured)


def test_no_estimate_before_the_steps_have_taken_long_enough(monkeypatch, capsys):
    monkeypatch.setattr(summary, "ESTIMATE_AFTER_SECONDS", 1e9)
    assert main(["run", "rope", "--size", "4", "--steps", "50"]) == 0
    assert "wall time to go" not in capsys.readouterr().err


def test_announced_on_stderr_when_stdout_is_redirected_and_not_with_quiet(tmp_path):
    with open(tmp_path / "out.txt", "w") as stdout:
        r = subprocess.run([sys.executable, "-m", "particledyn", "run", "rope", "--size", "4", "--steps", "3"],
                           stdout=stdout, stderr=subprocess.PIPE, text=True, env=ENV, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 2 and lines[0].startswith("particledyn run: rope: 4 particles"), r.stderr
    assert "3 steps" in lines[1]
    assert "steps            3" in (tmp_path / "out.txt").read_text()
    quiet = subprocess.run([sys.executable, "-m", "particledyn", "run", "rope", "--size", "4", "--steps", "3", "-q"],
                           capture_output=True, text=True, env=ENV, timeout=300, cwd=ROOT)
    assert quiet.returncode == 0 and quiet.stderr == "" and quiet.stdout == ""
