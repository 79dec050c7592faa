"""``examples/stiff_cloth.py --solver rk4 --allow-unstable`` promised to run beyond the stable step "to
watch it blow up", but the system's own check still refused the first step (``refused before the first
step: dt = 0.01667 s is beyond rk4's stability limit``): the option did nothing. Now it turns the check
off, the cloth steps, and the watchdog stops the blow-up (a step number > 0). ``--force`` without a
recording (stiff_cloth's ``--out`` left out, the other examples' ``--out ''``) did nothing either: it is
refused."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")


def _run(script, *args, cwd):
    return subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], capture_output=True, text=True,
                          env=ENV, timeout=300, cwd=cwd)


def test_allow_unstable_runs_until_the_watchdog_stops_it(tmp_path):
    r = _run("stiff_cloth.py", "--solver", "rk4", "--allow-unstable", "--size", "3", "--num-frames", "60",
             cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "refused before the first step" not in r.stderr, r.stderr
    assert "blew up at step" in r.stderr, r.stderr
    assert "blew up at step 0 " not in r.stderr


def test_without_allow_unstable_it_is_refused(tmp_path):
    r = _run("stiff_cloth.py", "--solver", "rk4", "--size", "3", "--num-frames", "1", cwd=tmp_path)
    assert r.returncode == 2 and "is unstable at dt" in r.stderr, r.stderr


def test_force_without_a_recording_is_refused(tmp_path):
    r = _run("stiff_cloth.py", "--force", "--size", "3", "--num-frames", "1", cwd=tmp_path)
    assert r.returncode == 2 and "--force lets --out replace" in r.stderr, r.stderr
    r = _run("rope.py", "--force", "--out", "", "--num-frames", "1", cwd=tmp_path)
    assert r.returncode != 0 and "--force lets --out replace" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_color_by_without_a_recording_is_refused(tmp_path):
    r = _run("hanging_cloth.py", "--color-by", "strain", "--out", "", "--num-frames", "1", "--size", "3", cwd=tmp_path)
    assert r.returncode == 2 and "--color-by strain colours the recording, and --out is ''" in r.stderr, r.stderr
