"""A signal that lands after a command is over, while the interpreter exits (Rerun's flush at exit,
a third Ctrl-C of an impatient user): the process ends with 128 + N, no traceback, no lost signal."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The program as the console script runs it (main() with argv None), with an exit callback
# registered before particledyn (so it runs last, after Rerun's) that signals the process itself:
# a signal during the interpreter's exit.
SCRIPT = """
import atexit, os, signal, sys
atexit.register(lambda: os.kill(os.getpid(), signal.{sig}))
sys.argv = ["particledyn", "scenes"]
from particledyn.cli import main
sys.exit(main())
"""


def as_from_a_terminal():
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_during_exit_ends_quietly_with_its_status(sig):
    env = dict(os.environ, RERUN_ANALYTICS="0", PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", SCRIPT.format(sig=sig)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120, preexec_fn=as_from_a_terminal)
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr
    assert proc.returncode == 128 + getattr(signal, sig), (proc.returncode, proc.stderr)
    assert "hanging-cloth" in proc.stdout  # the command itself ran to its end
