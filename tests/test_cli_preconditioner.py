"""``particledyn run --preconditioner auto|multigrid|jacobi``: passed to the implicit solvers
(implicit-euler, bdf2), refused in one line (exit 2) with any other solver, listed in ``--help``;
and the chooser's implicit step follows the preconditioner asked for."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import particledyn as pd
from particledyn import scenes
from particledyn.cli import main
from particledyn.cli.arguments import PRECONDITIONERS
from particledyn.solvers.implicit import PRECONDITIONERS as SOLVER_PRECONDITIONERS
from particledyn.system import ParticleSystem

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")


def _solver_of_run(monkeypatch, argv):
    """The solver object that ``particledyn run argv`` stepped with."""
    seen = []
    original = ParticleSystem.run

    def run(self, solver, *args, **kwargs):
        seen.append(solver)
        return original(self, solver, *args, **kwargs)

    monkeypatch.setattr(ParticleSystem, "run", run)
    assert main(["run", *argv]) == 0
    return seen[0]


def test_the_options_choices_are_the_solvers():
    assert tuple(PRECONDITIONERS) == tuple(SOLVER_PRECONDITIONERS)


def test_help_lists_the_option(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--preconditioner" in out and "multigrid" in out and "jacobi" in out


@pytest.mark.parametrize("solver, cls", [("implicit-euler", pd.ImplicitEuler), ("bdf2", pd.BDF2)])
@pytest.mark.parametrize("preconditioner", ["jacobi", "multigrid", "auto"])
def test_the_implicit_solvers_get_the_preconditioner(monkeypatch, capsys, solver, cls, preconditioner):
    used = _solver_of_run(monkeypatch, ["hanging-cloth", "--size", "6", "--steps", "2", "--solver", solver,
                                        "--preconditioner", preconditioner])
    assert type(used) is cls and used.preconditioner == preconditioner
    out = capsys.readouterr().out
    # the summary names the preconditioner that ran: auto picks block Jacobi on so small a system
    ran = "multigrid" if preconditioner == "multigrid" else "block Jacobi"
    assert f"CG preconditioned by {ran}" in out, out
    # the hierarchy's set-up is reported apart, inside the first step's time (and only where one was built)
    first = re.search(r"first step, with Warp compile/load: ([0-9.e+-]+) s(; the multigrid's set-up in it: ([0-9.e+-]+) s)?",
                      out)
    assert first, out
    if ran == "multigrid":
        assert first.group(3) is not None and used.multigrid_setup_seconds > 0.0
        assert float(first.group(3)) == float(f"{used.multigrid_setup_seconds:.3g}")
        assert float(first.group(3)) <= float(first.group(1))
    else:
        assert first.group(2) is None and used.multigrid_setup_seconds is None


def test_without_the_option_the_solver_keeps_auto(monkeypatch, capsys):
    used = _solver_of_run(monkeypatch, ["hanging-cloth", "--size", "6", "--steps", "1", "--solver", "implicit-euler"])
    assert used.preconditioner == "auto"


def _one_line_refusal(code, stderr):
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--preconditioner" in lines[0], stderr
    assert "Traceback" not in stderr


@pytest.mark.parametrize("argv", [
    ["--solver", "verlet", "--preconditioner", "multigrid"],
    ["--solver", "rk4", "--preconditioner", "jacobi"],
    ["--solver", "implicit-euler", "--preconditioner", "amg"],  # not a choice
])
def test_refused_in_one_line(capsys, argv):
    try:
        code = main(["run", "hanging-cloth", "--size", "6", "--steps", "1", *argv])
    except SystemExit as e:  # argparse's refusal
        code = e.code
    out = capsys.readouterr()
    _one_line_refusal(code, out.err)
    assert out.out == ""


def test_refused_with_the_scenes_own_explicit_solver_by_the_program():
    out = subprocess.run([sys.executable, "-m", "particledyn", "run", "hanging-cloth", "--size", "6", "--steps", "1",
                          "--preconditioner", "jacobi"], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120)
    _one_line_refusal(out.returncode, out.stderr)
    assert "--solver implicit-euler" in out.stderr and out.stdout == ""


def test_the_chooser_bounds_jacobis_step_where_auto_takes_the_multigrids():
    # at 112 per side omega_max * FRAME_DT > IMPLICIT_OMEGA_DT: the multigrid (auto, on this large
    # system) runs a step per frame, block Jacobi is held to omega_max dt <= IMPLICIT_OMEGA_DT
    scene = scenes.get_scene("hanging-cloth")
    system = scene.builder(112).build(device="cpu")
    w = system.omega_max()
    assert w * scenes.FRAME_DT > scenes.IMPLICIT_OMEGA_DT
    auto = scenes.choose(scene, system, pd.ImplicitEuler(), steps=1)
    jacobi = scenes.choose(scene, system, pd.ImplicitEuler(preconditioner="jacobi"), steps=1)
    assert auto.dt == pytest.approx(scenes.FRAME_DT) and auto.preconditioner == "multigrid"
    assert jacobi.dt == pytest.approx(scenes.IMPLICIT_OMEGA_DT / w) and jacobi.preconditioner == "jacobi"
