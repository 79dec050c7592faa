"""``particledyn sweep --out``: a file, a path under a file, a folder that cannot be created: one line
and exit status 2, never an internal error (and nothing replaced)."""

import os
from pathlib import Path

import pytest

from particledyn import cli

ARGS = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--vary", "stiffness_scale=1:2", "--steps", "2",
        "--solver", "symplectic-euler", "--quiet"]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "internal error" not in err[0], err[0]
    return err[0]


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
