"""``--force`` replaces an earlier run's outputs whole: the files of that command which this run does not
write are removed, so that none is taken for this run's (``sweep --force`` without ``--record`` left the
earlier sweep's worlds.rrd beside the new table; ``bench accuracy --force`` left the earlier study's
accuracy_<problem>.png plots). Only files the command itself names go; nothing else in the folder."""

import sys

import pytest

from particledyn import cli

SWEEP = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--vary", "stiffness_scale=1:2", "--steps", "2",
         "--solver", "symplectic-euler", "--quiet"]
OTHERS = {"notes.txt": "mine", "worlds.csv.bak": "mine", "worlds_old.rrd": "mine", "accuracy_mine.png": "mine",
          "accuracy.csv.old": "mine"}


def put_others(folder):
    for name, text in OTHERS.items():
        (folder / name).write_text(text)


def others_kept(folder):
    return all((folder / name).read_text() == text for name, text in OTHERS.items())


def test_sweep_force_without_record_removes_the_earlier_recording(tmp_path):
    out = tmp_path / "o"
    assert cli.main(SWEEP + ["--out", str(out), "--record", "0,1"]) == 0
    assert (out / "worlds.rrd").is_file()
    put_others(out)
    assert cli.main(SWEEP + ["--out", str(out), "--force"]) == 0
    assert not (out / "worlds.rrd").exists()
    assert (out / "worlds.csv").is_file() and others_kept(out)


def test_sweep_force_with_record_keeps_its_own_recording(tmp_path):
    out = tmp_path / "o"
    assert cli.main(SWEEP + ["--out", str(out), "--record", "0"]) == 0
    assert cli.main(SWEEP + ["--out", str(out), "--record", "1", "--force"]) == 0
    assert (out / "worlds.rrd").stat().st_size > 0


def test_sweep_force_without_pyarrow_removes_the_earlier_parquet_table(tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    out = tmp_path / "o"
    assert cli.main(SWEEP + ["--out", str(out)]) == 0
    assert (out / "worlds.parquet").is_file()
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow: ImportError
    assert cli.main(SWEEP + ["--out", str(out), "--force"]) == 0
    assert not (out / "worlds.parquet").exists() and (out / "worlds.csv").is_file()


def test_sweep_without_force_still_refuses_an_earlier_recording(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "worlds.rrd").write_text("earlier")
    assert cli.main(SWEEP + ["--out", str(out)]) == 2
    assert "worlds.rrd" in capsys.readouterr().err and (out / "worlds.rrd").read_text() == "earlier"


def test_bench_accuracy_force_removes_the_earlier_studys_plots(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "o"
    out.mkdir()
    for name in ("accuracy.csv", "accuracy_spring.png", "accuracy_stiff-cloth.png", "accuracy_hanging-cloth-77.png"):
        (out / name).write_text("earlier")  # an earlier study of other problems
    put_others(out)
    argv = ["bench", "accuracy", "--quick", "--problems", "projectile", "--solvers", "rk4", "--no-peer", "--levels",
            "2", "--repeats", "1", "--out", str(out)]
    assert cli.main(argv) == 2  # without --force: refused, nothing touched
    assert (out / "accuracy_spring.png").read_text() == "earlier"
    assert cli.main(argv + ["--force"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"accuracy.csv", "accuracy.json", "accuracy.md", "accuracy_projectile.png", *OTHERS}
    assert (out / "accuracy.csv").read_text() != "earlier" and others_kept(out)
    assert "removed " in capsys.readouterr().out
