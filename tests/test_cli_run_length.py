"""``particledyn run`` chooses the solver and step for the run it will make: ``--steps`` and
``--duration`` reach the chooser, so its reason, the choice line printed before step 1 and the
summary agree with the steps taken, and a refusal's advice, followed literally, works."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from particledyn import scenes
from particledyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")
CHOICE = re.compile(r"^particledyn run: (\S+), dt = (\S+) s, ([\d,]+) steps? \((\S+) s simulated\)(; .*)?$", re.M)


def _program(*argv):
    return subprocess.run([sys.executable, "-m", "particledyn", "run", *argv], capture_output=True, text=True,
                          env=ENV, cwd=ROOT, timeout=300)


def _summary(out: str, key: str) -> str:
    line = next(line for line in out.splitlines() if line.startswith(key))
    return line[len(key):].strip()


def _announced(err: str):
    m = CHOICE.search(err)
    assert m, err
    return m.group(1), float(m.group(2)), int(m.group(3).replace(",", "")), float(m.group(4)), m.group(5) or ""


def test_steps_reach_the_chooser_and_every_line_is_true():
    # at 32 per side the scene's dt is above verlet's stable step: the chooser says why it reduced it,
    # and counts the steps asked for, not the scene's 2 s
    out = _program("hanging-cloth", "--size", "32", "--steps", "3")
    assert out.returncode == 0, out.stderr
    solver, dt, steps, simulated, reason = _announced(out.stderr)
    assert (solver, steps) == ("verlet", 3) and "reduced" not in reason
    assert "for 2 s" not in out.stderr + out.stdout, out.stderr
    assert "3 steps, " in reason
    assert simulated == pytest.approx(3 * dt, rel=1e-3)
    # the summary agrees with the announcement
    assert _summary(out.stdout, "steps") == "3"
    assert float(_summary(out.stdout, "simulated time").split()[0]) == pytest.approx(3 * dt, rel=1e-3)
    assert f"verlet, dt = {dt:.3g} s" in out.stdout


def test_duration_reaches_the_chooser(capsys):
    assert main(["run", "hanging-cloth", "--size", "32", "--duration", "0.005"]) == 0
    err = capsys.readouterr().err
    solver, dt, steps, simulated, reason = _announced(err)
    assert "for 2 s" not in err and f"{steps:,} steps for 0.005 s" in reason, err
    assert steps == round(0.005 / dt) and abs(simulated - 0.005) <= 0.51 * dt


def test_a_budget_refusal_is_one_line_and_its_advice_works(capsys):
    # 200 s of verlet on the small cloth: more steps than the CPU's evaluation budget
    code = main(["run", "hanging-cloth", "--size", "16", "--solver", "verlet", "--duration", "200"])
    text = capsys.readouterr().err
    assert code == 2 and len(text.strip().splitlines()) == 1, text
    assert "for 200 s" in text, text
    at_most = float(re.search(r"a duration of at most (\S+) s", text).group(1))
    stable_below = float(re.search(r"give a dt below (\S+) s \(stable\)", text).group(1))
    # the advice, followed: a step count runs as many steps as asked
    assert main(["run", "hanging-cloth", "--size", "16", "--solver", "verlet", "--steps", "2000"]) == 0
    ran = capsys.readouterr()
    assert _announced(ran.err)[2] == 2000 and _summary(ran.out, "steps") == "2,000"
    # ... the duration it names and a dt below the stable step it names are accepted by the chooser and
    # the pre-flight stability check (running them is a minute of CPU: the chooser is what refused)
    scene = scenes.get_scene("hanging-cloth")
    system = scene.builder(16).build(device="cpu")
    choice = scenes.choose(scene, system, "verlet", duration=at_most)
    assert round(at_most / choice.dt) <= scenes.evaluation_budget(system)
    choice = scenes.choose(scene, system, "verlet", stable_below, duration=200.0)
    assert choice.dt == stable_below
    system.preflight(choice.solver, choice.dt)  # raises where the dt is not stable


@pytest.mark.parametrize("duration", [float("inf"), float("nan"), -1.0, 0.0, 1e308])
def test_the_chooser_refuses_a_duration_beyond_any_run(duration):
    scene = scenes.get_scene("rope")
    system = scene.builder(4).build(device="cpu")
    with pytest.raises(scenes.SceneError, match="duration"):
        scenes.choose(scene, system, duration=duration)
