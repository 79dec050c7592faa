"""``particledyn sweep --out``: a file, a path under a file, a folder that cannot be created: one line
and exit status 2, never an internal error (and nothing replaced)."""

import os
from pathlib import Path

import pytest

from particledyn import cli
from hostile import one_error_line

ARGS = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--vary", "stiffness_scale=1:2", "--steps", "2",
        "--solver", "symplectic-euler", "--quiet"]



@pytest.mark.parametrize("force", [False, True])
def test_out_naming_an_existing_file_is_refused_and_the_file_kept(tmp_path, capsys, force):
    # before: FileExistsError from mkdir after the batch was built, an "internal error" (exit status 1)
    path = tmp_path / "run.rrd"
    path.write_bytes(b"keep")
    assert cli.main(ARGS + ["--out", str(path)] + (["--force"] if force else [])) == 2
    assert "is not a folder" in one_error_line(capsys)
    assert path.read_bytes() == b"keep"


def test_out_under_a_file_is_refused(tmp_path, capsys):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"keep")
    assert cli.main(ARGS + ["--out", str(path / "sub")]) == 2
    assert "not a writable folder" in one_error_line(capsys)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc (no folder can be made in it)")
def test_a_folder_that_cannot_be_created_is_one_line(capsys):
    # /proc passes the permission checks of the owner, and mkdir there fails: the error names --out
    assert cli.main(ARGS + ["--out", "/proc/particledyn-sweep"]) == 2
    line = one_error_line(capsys)
    assert "--out /proc/particledyn-sweep: cannot create" in line, line  # (refused up front where not root)
    assert not Path("/proc/particledyn-sweep").exists()


@pytest.mark.parametrize("text,match", [
    ("steps = 2.5", "[sweep].steps must be an integer, got 2.5"),           # was a TypeError (internal error)
    ("steps = 2\nout = 5", "[sweep].out must be a string, got 5"),          # was a TypeError
    ('steps = 2\ngrid = "false"', "[sweep].grid must be true or false"),    # was True (bool("false"))
    ("steps = 2\nsamples = -5", "[sweep].samples must be >= 1, got -5"),   # was clamped to 1
    ("steps = 2\nseed = 1.5", "[sweep].seed must be an integer, got 1.5"),  # was passed on
    ("duration = -1.0", "[sweep].duration must be > 0, got -1.0"),          # was 1 step
])
def test_sweep_file_values_are_typed_as_the_options(tmp_path, capsys, monkeypatch, text, match):
    monkeypatch.chdir(tmp_path)  # (the default --out, ./sweep, would be made here)
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nscene = "hanging-cloth"\nsize = 4\nworlds = 2\n' + text
                    + '\n[sweep.vary]\nstiffness_scale = "1:2"\n')
    assert cli.main(["sweep", str(path), "--quiet"]) == 2
    assert match in one_error_line(capsys)
    assert not (tmp_path / "sweep").exists()


@pytest.mark.parametrize("option,value", [("--duration", "nan"), ("--duration", "inf"), ("--duration", "-1"),
                                          ("--seed", "-1"), ("--samples", "0"), ("--dt", "nan"), ("--steps", "0")])
def test_sweep_options_are_checked_as_run_checks_them(tmp_path, capsys, option, value):
    # before: --duration nan / inf were internal errors (converting to a step count), -1 ran 1 step,
    # --seed -1 and --samples 0 were taken (or clamped)
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--out", str(tmp_path / "o"), "--quiet"]
    if option != "--steps":
        argv += ["--steps", "2"] if option not in ("--duration",) else []
    with pytest.raises(SystemExit) as info:
        cli.main(argv + [option, value])
    assert info.value.code == 2
    assert f"argument {option}: must be" in one_error_line(capsys)


def test_a_duration_beyond_2_52_steps_is_refused_before_the_folder_is_made(tmp_path, capsys):
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--out", str(tmp_path / "o"), "--quiet",
            "--duration", "1e300"]
    assert cli.main(argv) == 2
    assert "at most 2^52" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("record,match", [("", "--record '': expected world indices"),
                                          (" , ", "--record ' , ': expected world indices"),
                                          ("0,1,0", "--record: world 0 is named twice")])
def test_an_empty_or_repeated_record_list_is_refused(tmp_path, capsys, record, match):
    # before: "" recorded nothing and 0,1,0 recorded world 0 twice, both in silence
    argv = ARGS + ["--out", str(tmp_path / "o"), "--record", record]
    assert cli.main(argv) == 2
    assert match in one_error_line(capsys)
    assert not (tmp_path / "o").exists()
