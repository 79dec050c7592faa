"""The run summary's ``linear solve`` line states the CG iterations a step on average and at most
(particledyn/cli/summary.py): both against the same steps taken one at a time outside the CLI,
each step's ``last_iterations`` read (the runs are deterministic on the CPU), on the fused path
(block Jacobi) and on the multigrid's reference path."""

import re

import numpy as np
import pytest

import particledyn as pd
from particledyn import scenes
from particledyn.cli import main
from particledyn.system import ParticleSystem

LINE = re.compile(r"^linear solve     .*: (\S+) iterations a step on average, ([\d,]+) at most over ([\d,]+) steps",
                  re.M)


@pytest.mark.parametrize("preconditioner", ["jacobi", "multigrid"])
def test_the_summary_states_the_mean_and_the_most_iterations_a_step(monkeypatch, capsys, preconditioner):
    steps = 5
    calls = []
    original = ParticleSystem.run

    def run(self, solver, dt, *args, **kwargs):
        calls.append(float(dt))
        return original(self, solver, dt, *args, **kwargs)

    monkeypatch.setattr(ParticleSystem, "run", run)
    argv = ["run", "hanging-cloth", "--size", "6", "--steps", str(steps), "--solver", "implicit-euler",
            "--preconditioner", preconditioner]
    assert main(argv) == 0
    m = LINE.search(capsys.readouterr().out)
    assert m
    monkeypatch.setattr(ParticleSystem, "run", original)
    # the oracle: the same scene and dt, one step a call, each step's iterations read
    system = scenes.get_scene("hanging-cloth").builder(6).build(device="cpu")
    solver = pd.ImplicitEuler(preconditioner=preconditioner)
    per_step = []
    for _ in range(steps):
        system.run(solver, calls[0], 1)
        per_step.append(solver.last_iterations)
    assert len(set(per_step)) > 1  # (the steps differ: a max that is not the mean or the last)
    assert int(m.group(3)) == steps
    assert int(m.group(2).replace(",", "")) == max(per_step)
    assert float(m.group(1)) == pytest.approx(np.mean(per_step), rel=5e-3)
    assert solver.most_iterations == max(per_step)
