"""A sweep file whose ``[sweep.vary]`` varies dt: without ``steps``, beside ``[sweep].dt``, or with a step
float32 cannot hold. The refusals named ``--vary dt=...``, ``--steps`` and ``--dt``, options not given
(``--dt and --vary dt=... exclude each other`` for a file's two keys). Now they name the file's keys, as
its other refusals do; the same values on the command line are still named as its options."""

import pytest

from particledyn import cli
from hostile import one_error_line

HEAD = '[sweep]\nscene = "hanging-cloth"\nsize = 3\nworlds = 2\n'


@pytest.mark.parametrize("body,message", [
    ('duration = 0.01\n[sweep.vary]\ndt = "1e-3:2e-3"\n',
     "s.toml: [sweep.vary].dt needs --steps or [sweep].steps (the worlds' common step count)"),
    ('dt = 1e-3\nsteps = 3\n[sweep.vary]\ndt = "1e-3:2e-3"\n',
     "s.toml: [sweep].dt and s.toml: [sweep.vary].dt exclude each other"),
    ('steps = 3\n[sweep.vary]\ndt = "1e-300:2e-3:log"\n',
     "s.toml: [sweep.vary].dt: world 0: 1e-300 s is below the smallest normal float32 number"),
])
def test_a_sweep_files_varied_dt_is_named_by_its_keys(tmp_path, capsys, monkeypatch, body, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(HEAD + body)
    assert cli.main(["sweep", "s.toml", "--out", "o", "--quiet"]) == 2
    assert message in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_the_command_lines_options_are_still_named_as_options(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sweep", "hanging-cloth", "--size", "3", "--worlds", "2", "--vary", "dt=1e-3:2e-3", "--dt",
                     "1e-3", "--steps", "2", "--out", "o", "--quiet"]) == 2
    assert "--dt and --vary dt=... exclude each other" in one_error_line(capsys)
