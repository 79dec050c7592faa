"""``pd.Recorder(path, system, overwrite=False)``: an existing file is refused (its bytes kept) with a
one-line message naming the file and ``overwrite=True``; ``overwrite=True`` replaces it; a device
is written to, never refused; examples take ``--force`` for the same rule."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import particledyn as pd
from particledyn.scenes import get_scene

pytest.importorskip("rerun")

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")


def _system():
    return get_scene("rope").builder(4, 0).build(device="cpu")


def _verifies(path) -> bool:
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                          env=ENV).returncode == 0


def test_an_existing_file_is_refused_and_kept(tmp_path):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"precious")
    with pytest.raises(pd.RecordingError) as info:
        pd.Recorder(path, _system())
    message = str(info.value)
    assert "\n" not in message and str(path) in message and "overwrite=True" in message, message
    assert info.value.path == str(path) and isinstance(info.value.cause, FileExistsError)
    assert path.read_bytes() == b"precious"


def test_overwrite_true_replaces_the_file(tmp_path):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"old")
    system = _system()
    with pd.Recorder(path, system, overwrite=True) as rec:
        system.run(pd.Verlet(), 1e-3, 2)
        rec.log()
    assert path.read_bytes() != b"old" and _verifies(path)


def test_record_passes_overwrite_on(tmp_path):
    path = tmp_path / "run.rrd"
    pd.record(_system(), pd.Verlet(), 1e-3, 2, path)
    with pytest.raises(pd.RecordingError, match="overwrite=True"):
        pd.record(_system(), pd.Verlet(), 1e-3, 2, path)
    rec = pd.record(_system(), pd.Verlet(), 1e-3, 4, path, every=2, overwrite=True)
    assert rec.frame_count == 3 and _verifies(path)


def test_a_device_is_written_to_not_refused():
    system = _system()
    with pd.Recorder(os.devnull, system) as rec:
        rec.log()
    assert rec.frame_count == 2


def test_the_readme_example_run_twice_stops_with_one_line_naming_overwrite(tmp_path, monkeypatch):
    readme = (ROOT / "README.md").read_text()
    code = readme.split("pd.Recorder(", 1)[0].rsplit("```python\n", 1)[1] + "pd.Recorder(" + \
        readme.split("pd.Recorder(", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    first = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert first, "the example wrote no file"
    with pytest.raises(pd.RecordingError) as info:
        exec(compile(code, "README.md", "exec"), {})
    assert "\n" not in str(info.value) and "overwrite=True" in str(info.value)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == first


def test_an_example_refuses_its_old_recording_unless_force(tmp_path):
    script = ROOT / "examples" / "rope.py"
    out = tmp_path / "rope.rrd"

    def run(*extra):
        return subprocess.run([sys.executable, str(script), "--device", "cpu", "--num-frames", "1", "--size", "4",
                               "--out", str(out), *extra], capture_output=True, text=True, env=ENV, timeout=300,
                              cwd=tmp_path)

    out.write_bytes(b"an earlier recording")  # (the refusal reads no file: any existing one is refused)
    before = out.read_bytes()
    again = run()
    assert again.returncode == 1
    lines = again.stderr.strip().splitlines()
    assert len(lines) == 1 and "--force" in lines[0] and str(out) in lines[0], again.stderr
    assert out.read_bytes() == before
    forced = run("--force")
    assert forced.returncode == 0, forced.stderr
    assert _verifies(out)
