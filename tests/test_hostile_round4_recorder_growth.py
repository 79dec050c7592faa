"""A write failure in mid-run (RLIMIT_FSIZE: "File too large") is raised by the first ``log()`` after the
file's writer saw it, whenever that is: Rerun batches what is logged and its file sink writes from its
own threads, so the failure is known only once those bytes reach the file. Under CPU load (or with
Rerun's batcher ticking slowly: RERUN_FLUSH_TICK_SECS=5, as here) that came after the 400 frames that
tests/test_recorder.py's test logged, and the error came from close(): the test failed 2 runs in ~8.
The script now logs until the error comes (with a deadline), so the result does not depend on how far
Rerun's threads lag."""

import os
import subprocess
import sys
import textwrap

import pytest

LIMIT = 200_000  # bytes the file may grow to

SCRIPT = """
import resource, signal, sys, time
import particledyn as pd
from particledyn.scenes import get_scene
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
system = get_scene("hanging-cloth").builder(12, 0).build()
rec = pd.Recorder(sys.argv[1], system, body="cloth")
deadline = time.monotonic() + 120
try:
    while time.monotonic() < deadline:  # until the failure comes: however far Rerun's writer lags
        system.run(pd.Verlet(), 1e-4, 1)
        rec.log()
        time.sleep(0.001)
    print("no error from log() within 120 s")
    sys.exit(4)
except pd.RecordingError as e:
    print("RecordingError:", e)
    print("frames", rec.frame_count)
    rec.close()  # closes; the failure is not raised twice
    sys.exit(3)
"""


def grow(tmp_path, **env):
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(SCRIPT).format(limit=LIMIT))
    out = tmp_path / "out.rrd"
    environment = dict(os.environ, RERUN_ANALYTICS="0", PYTHONWARNINGS="ignore", **env)
    environment.pop("RUST_LOG", None)
    r = subprocess.run([sys.executable, str(script), str(out)], capture_output=True, text=True, env=environment,
                       timeout=300, cwd=tmp_path)
    return r, out


@pytest.mark.parametrize("env", [{}, {"RERUN_FLUSH_TICK_SECS": "5"}], ids=["default", "lagging-writer"])
def test_a_file_that_cannot_grow_stops_the_run_at_a_log(tmp_path, env):
    r, out = grow(tmp_path, **env)
    assert r.returncode == 3, r.stdout + r.stderr  # raised by log(), not left for close()
    assert f"RecordingError: cannot write the recording {out}: File too large" in r.stdout
    assert int(r.stdout.split("frames")[1]) > 0
    assert os.path.getsize(out) <= LIMIT
    assert "WARN" not in r.stderr and "ERROR" not in r.stderr and "rerun" not in r.stderr.lower(), r.stderr
