"""Solver names spelled as ``particledyn run`` and ``pd.make_solver`` take them (``Verlet``, ``implicit_euler``)
in a sweep: a scene file's ``[scene] solver = "Verlet"`` was kept as spelt, so ``sweep`` found no batched form of it
and fell back to symplectic-euler, in silence (``run`` stepped the same file with Verlet), and ``sweep --solver
Verlet`` was refused. The scene file now keeps the solver's CLI name, and sweep reads ``--solver`` as run does."""

import csv

import pytest

from particledyn import cli
from particledyn.scenefile import load_scene

SCENE = ('[scene]\nsolver = "{solver}"\ndt = 5e-4\n[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nnail = "first-row"\n'
         '[[forces]]\ntype = "gravity"\n')


def table(path):
    with open(path) as fh:
        return [{k: v for k, v in r.items()} for r in csv.DictReader(fh)]


def test_a_scene_files_solver_is_kept_by_its_cli_name(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE.format(solver=" Implicit_Euler"))
    assert load_scene(tmp_path / "s.toml").solver == "implicit-euler"


def test_a_sweep_of_a_scene_file_steps_with_its_solver_however_spelt(tmp_path, capsys):
    for name, spelt in (("upper", "Verlet"), ("lower", "verlet")):
        (tmp_path / f"{name}.toml").write_text(SCENE.format(solver=spelt))
        assert cli.main(["sweep", str(tmp_path / f"{name}.toml"), "--worlds", "2", "--steps", "6",
                         "--out", str(tmp_path / name)]) == 0
        assert " steps of verlet in " in capsys.readouterr().out  # (was: of symplectic-euler, for "Verlet")
    assert table(tmp_path / "upper" / "worlds.csv") == table(tmp_path / "lower" / "worlds.csv")  # the same bits


@pytest.mark.parametrize("spelt", ["Verlet", "VERLET", " verlet"])
def test_sweep_solver_takes_the_names_run_takes(tmp_path, spelt):
    out = {}
    for name, solver in (("asked", spelt), ("plain", "verlet")):
        argv = ["sweep", "hanging-cloth", "--size", "3", "--worlds", "2", "--steps", "6", "--solver", solver,
                "--out", str(tmp_path / name), "--quiet"]
        assert cli.main(argv) == 0
        out[name] = table(tmp_path / name / "worlds.csv")
    assert out["asked"] == out["plain"]
