"""``particledyn run sweep.toml`` on a sweep file (a ``[sweep]`` table): the error was "sweep is not a known key
(did you mean 'scene'?)", which tells the user to rename the table and make a scene file of it. Now it says the
file is a sweep file and which command runs it."""

from particledyn import cli
from hostile import one_error_line


def test_a_sweep_file_given_to_run_says_which_command_runs_it(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[sweep]\nscene = "rope"\nworlds = 2\nsteps = 2\n')
    assert cli.main(["run", str(tmp_path / "s.toml"), "--quiet"]) == 2
    line = one_error_line(capsys)
    assert "s.toml: [sweep] makes this a sweep file: run it with particledyn sweep" in line, line
    assert "did you mean" not in line
