"""A scene file's own ``[scene].dt`` that the precision cannot hold is refused under its own name
(the message named ``--dt``, an option the command line did not have), by ``run`` and ``sweep``."""

import pytest

from particledyn import cli


@pytest.mark.parametrize("command", [["run"], ["sweep", "--worlds", "2"]])
def test_the_scene_files_dt_is_named_as_such(tmp_path, capsys, command):
    path = tmp_path / "tiny.toml"
    path.write_text("[scene]\ndt = 1e-320\n[[particles]]\nposition = [0, 1, 0]\n")
    assert cli.main([command[0], str(path), "--steps", "2", "--quiet", *command[1:],
                     *(["--out", str(tmp_path / "o")] if command[0] == "sweep" else [])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["particledyn: error: tiny.toml: [scene].dt 1e-320 s is below the smallest normal float32 number "
                   "(1.18e-38): the step would be lost to rounding"], err


def test_the_option_is_still_named_as_the_option(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text("[scene]\ndt = 1e-3\n[[particles]]\nposition = [0, 1, 0]\n")
    assert cli.main(["run", str(path), "--steps", "2", "--quiet", "--dt", "1e-40"]) == 2
    assert "error: --dt 1e-40 s is below the smallest normal float32 number" in capsys.readouterr().err
