"""``particledyn sweep``: the --vary ranges (NumPy oracles), the table against an in-process batch,
blow-ups in the table, and bad input as one line and exit status 2."""

import csv

import numpy as np
import pytest

import particledyn as pd
from particledyn import cli
from particledyn.scenes import get_scene
from particledyn.sweep import parse_range, sweep_values


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_ranges_zipped_log_and_grid():
    got = sweep_values(["stiffness_scale=0.5:8:log", "gravity=-5:-15"], 5, grid=False)
    np.testing.assert_allclose(got["stiffness_scale"], 0.5 * 2.0 ** np.arange(5))
    np.testing.assert_allclose(got["gravity"], [-5.0, -7.5, -10.0, -12.5, -15.0])
    grid = sweep_values(["drag=0:1", "stiffness_scale.bend=1:3"], 3, grid=True)
    assert len(grid["drag"]) == 9
    pairs = set(zip(grid["drag"].tolist(), grid["stiffness_scale.bend"].tolist()))
    assert pairs == {(a, b) for a in (0.0, 0.5, 1.0) for b in (1.0, 2.0, 3.0)}
    assert parse_range("dt=1e-4:1e-3:log") == ("dt", 1e-4, 1e-3, True)


@pytest.mark.parametrize("spec, match", [
    ("stiffness_scale", "expected NAME=LO:HI"),
    ("stiffness_scale=1:2:lin", "expected NAME=LO:HI"),
    ("stiffness=1:2", "unknown parameter 'stiffness'"),
    ("drag=a:2", "must be numbers"),
    ("drag=0:1:log", "log range needs LO and HI > 0"),
    ("x0=0:1", "unknown parameter 'x0'"),
])
def test_bad_ranges_are_scene_errors(spec, match):
    with pytest.raises(pd.SceneError, match=match):
        parse_range(spec)


def test_sweep_table_matches_the_batch(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "4", "--vary", "stiffness_scale=0.5:2:log",
            "--vary", "gravity=-5:-12", "--steps", "60", "--solver", "symplectic-euler", "--samples", "3",
            "--out", str(out), "--quiet"]
    assert cli.main(argv) == 0
    rows = read(out / "worlds.csv")
    assert [int(r["world"]) for r in rows] == [0, 1, 2, 3]
    values = sweep_values(["stiffness_scale=0.5:2:log", "gravity=-5:-12"], 4, grid=False)
    scene = get_scene("hanging-cloth")
    batch = pd.Batch(scene.builder(4), 4, values)
    strain, speed = batch.max_strain(), batch.max_speed()
    for _ in range(3):
        batch.run("symplectic-euler", scene.dt, 20)
        strain, speed = np.maximum(strain, batch.max_strain()), np.maximum(speed, batch.max_speed())
    e = batch.energies()["total"]
    for i, r in enumerate(rows):
        assert float(r["stiffness_scale"]) == values["stiffness_scale"][i]
        assert float(r["gravity"]) == values["gravity"][i]
        assert float(r["energy"]) == e[i]
        assert float(r["max_strain"]) == strain[i] and float(r["max_speed"]) == speed[i]
        assert r["blew_up"] == "False" and int(r["steps"]) == 60
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out / "worlds.parquet").to_pydict()
    assert table["energy"] == [float(r["energy"]) for r in rows]
    # the folder is not overwritten without --force
    assert cli.main(argv) == 2
    assert "exists" in capsys.readouterr().err
    assert cli.main(argv + ["--force"]) == 0


def test_a_world_that_blows_up_is_a_row(tmp_path):
    out = tmp_path / "dt"
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "3", "--vary", "dt=5e-4:0.05:log", "--steps", "40",
            "--solver", "symplectic-euler", "--out", str(out), "--quiet", "--samples", "2"]
    assert cli.main(argv) == 0
    rows = read(out / "worlds.csv")
    assert [r["blew_up"] for r in rows] == ["False", "False", "True"]
    assert int(rows[2]["blowup_step"]) >= 1 and int(rows[2]["blowup_particle"]) >= 0
    assert int(rows[2]["steps"]) == int(rows[2]["blowup_step"]) - 1
    assert int(rows[0]["steps"]) == 40


@pytest.mark.parametrize("extra, match", [
    (["--vary", "stiffness_scale=-1:1"], "'stiffness_scale': world 0 has -1.0"),
    (["--vary", "dt=1e-4:1e-3"], "--vary dt=... needs --steps"),
    (["--vary", "restitution=0:1", "--steps", "2"], "vary 'restitution': the scene has no planes"),
    (["--vary", "drag", "--steps", "3"], "expected NAME=LO:HI"),
    (["--worlds", "0"], "--worlds must be an integer >= 1"),
    (["--solver", "bdf2"], "a sweep runs"),
    (["--record", "0,9"], "world 9 out of range"),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, extra, match):
    argv = ["sweep", "hanging-cloth", "--size", "3", "--worlds", "2", "--out", str(tmp_path / "x"), "--quiet", *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err


def test_a_sweep_file_sets_what_the_command_line_leaves(tmp_path):
    (tmp_path / "sweep.toml").write_text(
        '[sweep]\nscene = "hanging-cloth"\nsize = 4\nworlds = 3\nsteps = 30\nsolver = "symplectic-euler"\n'
        'samples = 2\n[sweep.vary]\nstiffness_scale = "1:4:log"\n')
    assert cli.main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    rows = read(tmp_path / "a" / "worlds.csv")
    assert [float(r["stiffness_scale"]) for r in rows] == pytest.approx([1.0, 2.0, 4.0])
    assert all(int(r["steps"]) == 30 for r in rows)
    # the command line wins
    assert cli.main(["sweep", str(tmp_path / "sweep.toml"), "--worlds", "2", "--steps", "10", "--out",
                     str(tmp_path / "b"), "--quiet"]) == 0
    rows = read(tmp_path / "b" / "worlds.csv")
    assert len(rows) == 2 and int(rows[0]["steps"]) == 10
    (tmp_path / "bad.toml").write_text('[sweep]\nscene = "hanging-cloth"\nwrolds = 3\n')
    assert cli.main(["sweep", str(tmp_path / "bad.toml"), "--quiet"]) == 2
