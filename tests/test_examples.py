"""Every example script runs for two frames and writes a valid recording."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
ENV = dict(os.environ, RERUN_ANALYTICS="0")  # the same Warp kernel cache: compiles are reused


def test_examples_exist():
    names = {p.name for p in EXAMPLES}
    assert {"hanging_cloth.py", "cloth_drop.py", "bouncing_balls.py", "rope.py", "custom_field.py"} <= names


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_two_frames(script, tmp_path, device):
    out = tmp_path / f"{script.stem}.rrd"
    r = subprocess.run([sys.executable, str(script), "--device", device, "--num-frames", "2", "--out", str(out)],
                       capture_output=True, text=True, env=ENV, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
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
