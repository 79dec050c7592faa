"""Sweep files (a ``[sweep]`` table) with both ``steps`` and ``duration``: the steps won and the duration was
dropped, in silence (a scene file's ``[scene]`` refuses the pair). Now it is refused, naming the file; the command
line's ``--steps`` or ``--duration`` still wins over the file's other one. Its ``[sweep.vary]`` entries: a family's
scale written as a TOML dotted key (``stiffness_scale.shear = "1:2"``, a nested table) was refused, and a bad entry
was named as ``--vary 'foo=1:2'``, an option not given; now the dotted key is that family's scale and an entry is
named by its key."""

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


# --- [sweep.vary] -----------------------------------------------------------------------------------------------

def test_a_family_written_as_a_dotted_key_is_that_familys_scale(tmp_path, monkeypatch):
    # TOML reads `stiffness_scale.shear = "1:2"` as a table {stiffness_scale: {shear: "1:2"}}: it was refused as
    # "[sweep.vary] must be a table of NAME = ..." (only the quoted key "stiffness_scale.shear" passed)
    monkeypatch.chdir(tmp_path)
    for name, line in (("dotted", 'stiffness_scale.shear = "1:2"'), ("quoted", '"stiffness_scale.shear" = "1:2"')):
        (tmp_path / f"{name}.toml").write_text(HEAD + f"steps = 3\n[sweep.vary]\n{line}\n")
        assert cli.main(["sweep", f"{name}.toml", "--out", name, "--quiet"]) == 0
    assert rows(tmp_path / "dotted" / "worlds.csv") == rows(tmp_path / "quoted" / "worlds.csv")
    assert [float(r["stiffness_scale.shear"]) for r in rows(tmp_path / "dotted" / "worlds.csv")] == [1.0, 2.0]


@pytest.mark.parametrize("line,says", [
    # [sweep.vary]'s entries (the messages named --vary 'foo=1:2', an option not given)
    ('[sweep.vary]\nfoo = "1:2"', "s.toml: [sweep.vary].foo = '1:2': unknown parameter 'foo'"),
    ('[sweep.vary]\ngravity = "-5"', "s.toml: [sweep.vary].gravity = '-5': expected NAME=LO:HI or NAME=LO:HI:log"),
    ('[sweep.vary]\nmass_scale = "-1:1:log"', "s.toml: [sweep.vary].mass_scale = '-1:1:log': a log range needs LO and HI > 0"),
    ('[sweep.vary]\ngravity = 5', 's.toml: [sweep.vary].gravity must be a string "LO:HI[:log]", got 5'),
    # the file's solver, dt and device (the messages named --solver, --dt and --device)
    ('solver = "bdf2"', "s.toml: [sweep].solver 'bdf2': a sweep runs"),
    ("dt = 1e-300", "s.toml: [sweep].dt 1e-300 s is below the smallest normal float32 number"),
    ('device = "gpu"', "s.toml: [sweep].device 'gpu' is not a device: use cpu, cuda or cuda:N"),
])
def test_a_files_bad_entry_is_named_by_its_key_not_as_an_option(tmp_path, capsys, monkeypatch, line, says):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD + f"steps = 3\n{line}\n")
    assert cli.main(["sweep", "s.toml", "--out", "o", "--quiet"]) == 2
    err = one_error_line(capsys)
    assert says in err and "--vary" not in err and "--solver" not in err and "--dt" not in err, err
    assert not (tmp_path / "o").exists()


# --- --grid without --vary --------------------------------------------------------------------------------------

def test_grid_without_a_vary_is_refused(tmp_path, capsys):
    # (it was ignored: N identical worlds, not the product of anything)
    argv = ["sweep", "hanging-cloth", "--size", "3", "--worlds", "3", "--grid", "--steps", "2",
            "--out", str(tmp_path / "o"), "--quiet"]
    assert cli.main(argv) == 2
    assert "--grid takes the product of the --vary ranges, but none is given" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()
    assert cli.main(argv + ["--vary", "gravity=-5:-15"]) == 0  # one range: its 3 values
    assert [float(r["gravity"]) for r in rows(tmp_path / "o" / "worlds.csv")] == [-5.0, -10.0, -15.0]


def test_the_command_lines_options_are_still_named_as_options(tmp_path, capsys):
    argv = ["sweep", "hanging-cloth", "--size", "3", "--worlds", "2", "--steps", "2", "--out", str(tmp_path / "o"),
            "--quiet"]
    assert cli.main(argv + ["--solver", "bdf2"]) == 2
    assert "--solver 'bdf2': a sweep runs" in one_error_line(capsys)
    assert cli.main(argv + ["--device", "gpu"]) == 2
    assert "--device 'gpu' is not a device" in one_error_line(capsys)
