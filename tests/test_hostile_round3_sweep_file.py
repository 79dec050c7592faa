"""Sweep files (a ``[sweep]`` table) with both ``steps`` and ``duration``: the steps won and the duration was
dropped, in silence (a scene file's ``[scene]`` refuses the pair). Now it is refused, naming the file; the command
line's ``--steps`` or ``--duration`` still wins over the file's other one."""

import csv

import pytest

from particledyn import cli
from hostile import one_error_line

HEAD = '[sweep]\nscene = "hanging-cloth"\nsize = 3\nworlds = 2\n'


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_steps_and_duration_both_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD + "steps = 4\nduration = 1.0\n")
    assert cli.main(["sweep", "s.toml", "--out", "o", "--quiet"]) == 2
    assert "s.toml: [sweep] takes duration or steps, not both" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("file,option,steps", [("steps = 4", ["--duration", "0.0015"], 3),
                                               ("duration = 1.0", ["--steps", "5"], 5)])
def test_the_command_line_still_wins_over_the_files_other_one(tmp_path, monkeypatch, file, option, steps):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD + f"dt = 0.0005\n{file}\n")
    assert cli.main(["sweep", "s.toml", "--out", "o", "--quiet", *option]) == 0
    assert [int(r["steps"]) for r in rows(tmp_path / "o" / "worlds.csv")] == [steps, steps]
