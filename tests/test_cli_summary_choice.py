"""The run summary says what was chosen and why (the ``choice`` line: solver, dt and steps, each
with where it came from) and, for the implicit solvers, the preconditioner that ran and the CG
iterations a step measured in the run (the ``linear solve`` line)."""

import re

import pytest

from particledyn import scenes
from particledyn.cli import main
from particledyn.system import ParticleSystem

SOLVE = re.compile(r"^linear solve     CG preconditioned by (multigrid|block Jacobi) \(([^)]*)\): (\S+) iterations a "
                   r"step on average, ([\d,]+) at most over ([\d,]+) steps \(([\d,]+) in all, (\d+) in the last step"
                   r"(?:; predicted about (\d+))?\)$", re.M)


def _line(out: str, key: str) -> str:
    return next(line for line in out.splitlines() if line.startswith(key))[len(key):].strip()


def _run(monkeypatch, capsys, argv):
    """(stdout, the solver object the run stepped with)."""
    seen = []
    original = ParticleSystem.run

    def run(self, solver, *args, **kwargs):
        seen.append(solver)
        return original(self, solver, *args, **kwargs)

    monkeypatch.setattr(ParticleSystem, "run", run)
    assert main(["run", *argv]) == 0
    return capsys.readouterr().out, seen[0]


def test_the_scenes_own_choice_says_where_each_part_came_from(monkeypatch, capsys):
    out, solver = _run(monkeypatch, capsys, ["hanging-cloth", "--size", "8", "--steps", "3"])
    scene = scenes.get_scene("hanging-cloth")
    limit = scene.builder(8).build(device="cpu").max_stable_dt(solver)
    assert scene.dt < 0.8 * limit  # the scene's dt is kept: the line says it is below the stable step
    assert _line(out, "choice") == (f"verlet (the scene's solver), dt = {scene.dt:.3g} s (the scene's dt, below 0.8 of "
                                    f"verlet's estimated stable step {limit:.3g} s); 3 steps: --steps")
    assert not SOLVE.search(out)  # no linear solve in an explicit run


def test_options_given_are_named(monkeypatch, capsys):
    out, _ = _run(monkeypatch, capsys,
                  ["rope", "--size", "4", "--solver", "rk4", "--dt", "1e-4", "--duration", "0.001"])
    assert _line(out, "choice") == "rk4 (--solver), dt = 0.0001 s (--dt); 10 steps: --duration 0.001 s"


def test_a_chooser_reason_is_kept_with_the_steps(monkeypatch, capsys):
    out, _ = _run(monkeypatch, capsys, ["hanging-cloth", "--size", "32", "--steps", "2"])
    line = _line(out, "choice")
    assert line.startswith("dt = ") and "0.8 of verlet's estimated stable step" in line
    assert line.endswith("2 steps: --steps")


@pytest.mark.parametrize("solver, preconditioner, ran", [("implicit-euler", None, "block Jacobi"),
                                                         ("implicit-euler", "multigrid", "multigrid"),
                                                         ("bdf2", "jacobi", "block Jacobi")])
def test_the_linear_solve_line_holds_the_runs_iterations(monkeypatch, capsys, solver, preconditioner, ran):
    argv = ["hanging-cloth", "--size", "6", "--steps", "4", "--solver", solver]
    if preconditioner:
        argv += ["--preconditioner", preconditioner]
    out, used = _run(monkeypatch, capsys, argv)
    m = SOLVE.search(out)
    assert m, out
    assert m.group(1) == ran
    assert m.group(2) == (f"--preconditioner {preconditioner}" if preconditioner else "auto: multigrid where it pays")
    total = used.total_iterations
    assert total > 0 and int(m.group(6).replace(",", "")) == total and int(m.group(5)) == 4
    assert float(m.group(3)) == pytest.approx(total / 4, rel=5e-3)
    assert int(m.group(7)) == used.last_iterations
    assert int(m.group(4)) == used.most_iterations
    # the chooser's prediction for this solver and dt
    scene = scenes.get_scene("hanging-cloth")
    system = scene.builder(6).build(device="cpu")
    predicted = scenes.choose(scene, system, type(used)(preconditioner=used.preconditioner), steps=4).iterations
    assert int(m.group(8)) == round(predicted)


def test_a_scene_files_choice_is_named_as_the_files(monkeypatch, capsys, tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('[scene]\nsolver = "symplectic-euler"\ndt = 0.002\nduration = 0.01\n\n[[particles]]\n'
                    'position = [0, 1, 0]\nmass = 1.0\n\n[[forces]]\ntype = "gravity"\n')
    out, _ = _run(monkeypatch, capsys, [str(path)])
    assert _line(out, "choice") == ("symplectic-euler (the scene file's), dt = 0.002 s (the scene file's dt); "
                                    "5 steps: the scene's 0.01 s")
