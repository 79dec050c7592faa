"""``particledyn sweep --record`` onto a disk that fills: one line naming the file and the cause and
exit status 2, at the first frame after the failed write (Rerun's own file sink used to block for ever in its flush: the
sweep never ended)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hostile import TINY_FS

ROOT = Path(__file__).resolve().parents[1]




@pytest.mark.skipif(TINY_FS is None, reason="cannot mount a private tmpfs here (needs unshare and mount rights)")
def test_a_full_disk_ends_a_recorded_sweep_with_one_line(tmp_path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    out = mnt / "s"
    command = (f"mount -t tmpfs -o size=64k tmpfs {mnt} && exec {sys.executable} -m particledyn sweep hanging-cloth "
               f"--size 8 --worlds 4 --vary stiffness_scale=1:2 --steps 20000 --samples 2000 --record 0,1,2,3 "
               f"--quiet --out {out}")
    r = subprocess.run([*TINY_FS, "sh", "-c", command], capture_output=True, text=True, cwd=ROOT, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"particledyn: error: cannot write the recording {out / 'worlds.rrd'}: "
                               f"No space left on device; the sweep stopped at step "), lines[0]
    stopped = int(lines[0].rsplit("at step ", 1)[1].split(" of ")[0].replace(",", ""))
    assert 0 < stopped < 20000  # at once, not after the whole sweep
