"""Every example script runs for two frames, quietly, and writes a valid recording."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
ENV = dict(os.environ, RERUN_ANALYTICS="0")  # the same Warp kernel cache: compiles are reused
ENV.pop("RUST_LOG", None)


def _run(script, tmp_path, *args):
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, env=ENV,
                          timeout=300, cwd=tmp_path)


def test_examples_exist():
    names = {p.name for p in EXAMPLES}
    assert {"hanging_cloth.py", "cloth_drop.py", "bouncing_balls.py", "rope.py", "custom_field.py",
            "stiff_cloth.py"} <= names


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_steps_through_system_run_and_records_through_pd_recorder(script):
    """The examples show the public path: ``system.run`` for the steps, ``pd.Recorder`` for the recording
    (no per-step loop of their own, no private recorder module)."""
    tree = ast.parse(script.read_text())
    calls = {ast.unparse(node.func) for node in ast.walk(tree) if isinstance(node, ast.Call)}
    assert any(c.endswith("system.run") for c in calls), sorted(calls)
    assert "pd.Recorder" in calls, sorted(calls)
    assert not any(c.endswith("solver.step") for c in calls), sorted(calls)
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                for alias in node.names if node.module == "particledyn.recorder"}
    assert not imported


# hanging_cloth (the README's) runs by default; the others are slow studies (`pytest -m slow`)
@pytest.mark.parametrize("script", [s if s.stem == "hanging_cloth" else pytest.param(s, marks=pytest.mark.slow)
                                    for s in EXAMPLES], ids=lambda p: p.stem)
def test_example_runs_two_frames(script, tmp_path, device):
    out = tmp_path / f"{script.stem}.rrd"
    r = _run(script, tmp_path, "--device", device, "--num-frames", "2", "--out", str(out))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    # as quiet as the CLI: no Warp banner, no module-load lines, nothing from Rerun
    assert r.stderr == "", r.stderr
    assert "Warp" not in r.stdout and "Module" not in r.stdout, r.stdout
    assert out.is_file() and out.stat().st_size > 0
    from rerun.chunk import RrdReader

    store = RrdReader(str(out)).store()
    frames = set()
    for chunk in store.stream().to_chunks():
        rb = chunk.to_record_batch()
        if not chunk.is_static and "frame" in rb.schema.names and chunk.entity_path.startswith("/world/"):
            frames.update(rb.column("frame").to_pylist())
    assert frames == {0, 1, 2}  # the initial state and two frames
    v = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(out)], capture_output=True, env=ENV)
    assert v.returncode == 0, v.stderr


def test_verbose_shows_warps_messages(tmp_path):
    r = _run(ROOT / "examples" / "rope.py", tmp_path, "--device", "cpu", "--num-frames", "1", "--out", "",
             "--verbose")
    assert r.returncode == 0, r.stderr
    assert "Warp" in r.stdout + r.stderr


@pytest.mark.parametrize("args", [["--size", "2"], ["--size", "x"], ["--num-frames", "-1"]], ids=str)
def test_example_refuses_bad_sizes_in_one_line(args, tmp_path):
    r = _run(ROOT / "examples" / "rope.py", tmp_path, *args, "--out", "")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("rope.py: error: argument"), r.stderr
