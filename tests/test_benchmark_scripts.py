"""The benchmark scripts refuse a device that is not there in one line, without a traceback.

Oracle: the scripts' exit status and output, run as a user runs them (a fresh Python process).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(wp.is_cuda_available(), reason="this machine has a CUDA device")
def test_a_missing_cuda_device_ends_in_one_line():
    # (implicit_scale.py and recording_overhead.py refuse it through the same resolve_device)
    script = "newton_peer.py"
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), "--device", "cuda:0"],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "RERUN_ANALYTICS": "0"})
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{script}: device 'cuda:0' is not available"), last
