"""A scene file's ``body`` (and ``pd.Recorder(body=...)``) that is no single entity name: ``body = ""``
was recorded under ``/world/body/`` (the name given replaced in silence), ``".."`` and ``"."`` under an
entity named ``..`` or ``.``, ``"a b"`` and ``"a\\\\b"`` rewritten by Rerun (with a warning on stderr:
``/world/a\\ b``, ``/world/ab``), ``"a/b"`` nested and ``"/"`` recorded as "body". Now such a body is
refused by name (the file and its key; the Recorder's option), before any run; a plain name records
under ``/world/<body>/``."""

import pytest

RrdReader = pytest.importorskip("rerun.chunk").RrdReader  # (Rerun: where the recorder's tests run)

import particledyn as pd
from hostile import one_error_line
from particledyn.cli import main
from particledyn.scenefile import load_scene

SCENE = """
[scene]
steps = 2
body = {body}

[[particles]]
positions = [[0.0, 1.0, 0.0], [0.1, 1.0, 0.0]]
mass = 0.01
"""

BAD = ['""', '".."', '"."', '"a b"', "'a\\b'", '"a/b"', '"/"', '"  "', '"a#b"', '"\\n"']


def write(tmp_path, body):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.format(body=body))
    return path


@pytest.mark.parametrize("body", BAD)
def test_a_body_that_is_no_entity_name_is_refused_by_name(tmp_path, body):
    with pytest.raises(pd.SceneError, match=r"scene\.toml: \[scene\]\.body must be a name of letters, digits"):
        load_scene(write(tmp_path, body))


@pytest.mark.parametrize("body", ['""', '".."'])
def test_the_command_line_says_one_line_and_writes_nothing(tmp_path, capsys, body):
    out = tmp_path / "run.rrd"
    assert main(["run", str(write(tmp_path, body)), "--out", str(out)]) == 2
    assert "[scene].body must be a name" in one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("body", ["", "..", ".", "a b", "a\\b", "a/b", "/cloth"])
def test_the_recorder_refuses_it_too(tmp_path, body):
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    with pytest.raises(pd.SceneError, match=r"^Recorder: body must be a name of letters"):
        pd.Recorder(tmp_path / "run.rrd", b.build(device="cpu"), body=body)
    assert not (tmp_path / "run.rrd").exists()


@pytest.mark.parametrize("body", ["cloth", "rope-2", "v1.5", "körper"])
def test_a_plain_name_records_under_world_body(tmp_path, body):
    out = tmp_path / "run.rrd"
    assert main(["run", str(write(tmp_path, f'"{body}"')), "--out", str(out), "--quiet"]) == 0
    paths = RrdReader(str(out)).store().schema().entity_paths()
    assert f"/world/{body}/particles" in paths
