"""A sweep file's ``[sweep.vary]`` with a ``--vary`` on the command line. Any ``--vary`` dropped every range
of the file, in silence: ``sweep s.toml --vary stiffness_scale=1:2`` on a file varying gravity ran the
template's gravity in every world. Now a ``--vary`` replaces the file's range of its name and keeps the
others (the command line still wins where both name a parameter)."""

import csv

from particledyn import cli

HEAD = '[sweep]\nscene = "hanging-cloth"\nsize = 3\nworlds = 3\nsteps = 2\n[sweep.vary]\ngravity = "-5:-15"\n'


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_a_command_line_range_adds_to_the_files_ranges(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD)
    assert cli.main(["sweep", "s.toml", "--vary", "stiffness_scale=1:3", "--out", "o", "--quiet"]) == 0
    got = rows(tmp_path / "o" / "worlds.csv")
    assert [float(r["gravity"]) for r in got] == [-5.0, -10.0, -15.0]
    assert [float(r["stiffness_scale"]) for r in got] == [1.0, 2.0, 3.0]


def test_a_command_line_range_of_the_same_name_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD)
    assert cli.main(["sweep", "s.toml", "--vary", "gravity=-1:-3", "--out", "o", "--quiet"]) == 0
    got = rows(tmp_path / "o" / "worlds.csv")
    assert [float(r["gravity"]) for r in got] == [-1.0, -2.0, -3.0] and "stiffness_scale" not in got[0]
