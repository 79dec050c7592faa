"""``particledyn interact`` ends promptly on SIGTERM and SIGINT: the one line, the status, and the
process gone within a fraction of a second of the signal."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_interact_exits_promptly_after_a_signal(sig):
    proc = subprocess.Popen([sys.executable, "-m", "particledyn", "interact", "--port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, RERUN_ANALYTICS="0"))
    try:
        assert proc.stdout.readline().startswith("particledyn interact: open http://127.0.0.1:")
        time.sleep(0.2)
        t0 = time.perf_counter()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
        seconds = time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + sig
    assert err.splitlines() == ["particledyn: interrupted (Ctrl-C)" if sig == signal.SIGINT
                                else "particledyn: stopped by SIGTERM"]
    # (Python's own teardown of Warp took ~2 s here; the server itself stops in ~50 ms)
    assert seconds < 0.75, f"{seconds:.2f} s from the signal to the exit"
