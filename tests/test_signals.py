"""Signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP end a command with one line and exit status
128 + N, at any moment, after closing the recording so that it verifies."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from particledyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")
LONG = ["--steps", "100000000"]  # never finishes within a test


STARTED = []  # every command a test starts: killed after the test if still running (no orphans)


def as_from_a_terminal():
    """The signals a command sees from a terminal: default dispositions (a test runner started under
    nohup, or its worker processes, may ignore SIGHUP or SIGINT, and an ignored signal stays ignored)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


@pytest.fixture(autouse=True)
def _no_orphans():
    yield
    while STARTED:
        proc = STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def start(*args, env=None, **kw):
    kw.setdefault("preexec_fn", as_from_a_terminal)
    proc = subprocess.Popen([sys.executable, "-m", "particledyn", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env or ENV, cwd=ROOT, **kw)
    STARTED.append(proc)
    return proc


def wait_until_stepping(proc, deadline=240.0) -> str:
    """Reads the run's stderr until its wall-time estimate (printed after the first timed steps:
    the run is stepping) and returns what it read. (A recording's size is no sign: the first frame
    with its static data is already ~85 kB.)"""
    t0, read = time.monotonic(), []
    while True:
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "".join(read) + proc.communicate()[1]
        read.append(line)
        if " to go (" in line:
            return "".join(read)
        assert time.monotonic() - t0 < deadline, "the run never started stepping: " + "".join(read)


def verify(path):
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True, env=ENV)


def frames_in(path, body="cloth"):
    from rerun.chunk import RrdReader

    frames = set()
    store = RrdReader(str(path)).store()
    for chunk in store.stream().filter(content=f"/world/{body}/particles", components="Points3D:positions").to_chunks():
        if not chunk.is_static:
            frames.update(chunk.to_record_batch().column("frame").to_pylist())
    return frames


# Each of these tests starts a fresh process (importing Warp and particledyn, ~2 s on two cores): the
# default run keeps Ctrl-C through a recording run, Ctrl-C early in start-up, Ctrl-C to `interact` and
# the handlers restored; the other signals and moments are slow studies (`pytest -m slow`) of the same
# handler.
SLOW = pytest.mark.slow


@pytest.mark.parametrize("sig, words", [pytest.param(signal.SIGTERM, "stopped by SIGTERM", marks=SLOW),
                                        pytest.param(signal.SIGHUP, "stopped by SIGHUP", marks=SLOW),
                                        (signal.SIGINT, "interrupted (Ctrl-C)")], ids=["TERM", "HUP", "INT"])
def test_a_signal_ends_a_recording_run_like_ctrl_c(tmp_path, sig, words):
    out = tmp_path / "run.rrd"
    proc = start("run", "hanging-cloth", "--size", "6", *LONG, "--every", "3", "--out", out)
    before = wait_until_stepping(proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    stderr = before + stderr
    assert proc.returncode == 128 + sig
    lines = [line for line in stderr.splitlines() if not line.startswith("particledyn run: ")]  # the choice
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith(f"particledyn: {words} at step "), lines[0]
    assert stdout == ""  # no summary after an interruption
    assert verify(out).returncode == 0  # the footer was written
    held = int(re.search(r"holds the (\d+) frames", lines[0]).group(1))
    step = int(re.search(r"at step ([\d,]+) of", lines[0]).group(1).replace(",", ""))
    assert frames_in(out) == set(range(held))  # the message tells what the file holds
    # frame 0 and one every 3 steps (the last one may be the signal's victim, never half of it)
    assert held in (step // 3, step // 3 + 1)


@pytest.mark.parametrize("delay", [0.02, 0.1, 0.4, pytest.param(1.0, marks=SLOW), pytest.param(2.0, marks=SLOW)])
def test_ctrl_c_at_any_moment_of_start_up_is_one_line_and_130(tmp_path, delay):
    """From the moment the command line runs: parsing, scene building, Warp's init, kernel loading,
    the first steps. (The Python import of particledyn before it is outside the command line.)"""
    argv = ["run", "rope", "--size", "6", "--steps", "100000000", "--out", str(tmp_path / "r.rrd")]
    code = f"import sys, particledyn.cli as c; print('ready', flush=True); sys.exit(c.main({argv!r}))"
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=ENV, cwd=ROOT, preexec_fn=as_from_a_terminal)
        STARTED.append(proc)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
        if "particledyn" in stderr or proc.returncode != -signal.SIGINT:
            break
        # else it landed in this harness, between its print and main() (no particledyn frame): again
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if not line.startswith("particledyn run: ")]  # the choice
    assert len(lines) == 1 and lines[0].startswith("particledyn: interrupted (Ctrl-C)"), stderr
    if (tmp_path / "r.rrd").exists():  # the recording had been opened: it is closed and valid
        assert verify(tmp_path / "r.rrd").returncode == 0


@SLOW
def test_ctrl_c_while_warp_compiles_kernels(tmp_path):
    """A fresh kernel cache: Warp compiles the scene's modules after its init line; Ctrl-C then."""
    env = dict(ENV, WARP_CACHE_PATH=str(tmp_path / "cache"))
    proc = start("run", "rope", "--size", "5", *LONG, "--verbose", env=env)
    for line in proc.stdout:  # with --verbose, Warp's own lines are on stdout
        if "initialized" in line:
            break
    else:
        pytest.fail(proc.communicate())
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    rest, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr + rest
    ours = [line for line in stderr.splitlines() if line.startswith("particledyn:")]
    assert ours and ours[-1].startswith("particledyn: interrupted (Ctrl-C)") and len(ours) == 1, stderr


@SLOW
def test_an_ignored_sighup_stays_ignored(tmp_path):
    """``nohup particledyn run ...``: the hang-up it was started ignoring does not stop it."""
    out = tmp_path / "run.rrd"
    proc = start("run", "hanging-cloth", "--size", "6", *LONG, "--every", "3", "--out", out,
                 preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    wait_until_stepping(proc)
    proc.send_signal(signal.SIGHUP)
    time.sleep(1.0)
    assert proc.poll() is None  # still running
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in stderr
    assert verify(out).returncode == 0


def test_main_restores_the_signal_handlers(capsys):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    assert main(["scenes"]) == 0
    assert {s: signal.getsignal(s) for s in before} == before


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=SLOW)], ids=["INT", "TERM"])
def test_interact_stops_on_a_signal_with_one_line(sig):
    proc = start("interact", "--port", "0")
    assert proc.stdout.readline().startswith("particledyn interact: open http://127.0.0.1:")  # serving
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig
    assert stderr.splitlines() == ["particledyn: interrupted (Ctrl-C)" if sig == signal.SIGINT
                                   else "particledyn: stopped by SIGTERM"]


def test_a_signal_in_code_whose_exceptions_python_ignores_is_not_printed_and_is_raised_at_the_next_check(monkeypatch):
    """A signal landing in a finalizer (or an import lock's weakref callback) is not reported by
    Python's unraisable hook ("Exception ignored in ..."); the guard raises it at its next check."""
    from particledyn.cli.signals import Interrupted, SignalGuard

    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    guard = SignalGuard()
    with guard:
        class Dies:
            def __del__(self):
                guard._handle(signal.SIGINT, None)

        Dies()  # collected at once: its __del__'s exception goes to the unraisable hook
        assert seen == []
        with pytest.raises(Interrupted):
            guard.check()
    assert sys.unraisablehook == seen.append  # the caller's hook back
