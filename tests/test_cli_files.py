"""Files: ``--out`` never loses a file, every output path is checked before any work, and a
recording that cannot be written stops the run at once with one line naming the file and the cause."""

import contextlib
import os
import re
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hostile import TINY_FS

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")
SCENE = "[scene]\nsteps = 3\n[[particles]]\nposition = [0, 1, 0]\n[[forces]]\ntype = \"gravity\"\n"


def cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "particledyn", *map(str, args)], capture_output=True, text=True,
                          env=env or ENV, timeout=timeout, cwd=ROOT)


def one_error_line(r, message):
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if not line.startswith("particledyn run: ")]  # the choice
    assert len(lines) == 1 and "Traceback" not in r.stdout + r.stderr, r.stderr
    assert lines[0].startswith("particledyn: error: ") and message in lines[0], lines[0]
    return lines[0]


def verifies(path) -> bool:
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                          env=ENV).returncode == 0


def test_out_never_replaces_an_existing_file_without_force(tmp_path, cli_here):
    out = tmp_path / "old.rrd"
    out.write_bytes(b"an earlier recording")
    # the refusal in this process (it comes before any work; refusals in a fresh process: test_cli.py),
    # the recording that replaces the file in one
    r = cli_here("run", "rope", "--size", "4", "--steps", "2", "--out", out)
    one_error_line(r, f"--out {out} already exists: add --force to replace it")
    assert out.read_bytes() == b"an earlier recording" and r.stdout == ""
    r = cli("run", "rope", "--size", "4", "--steps", "2", "--out", out, "--force")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() != b"an earlier recording" and verifies(out)


@pytest.mark.parametrize("spelling", ["same", "dotted", "symlink", "hardlink"])
@pytest.mark.parametrize("force", [False, True], ids=["", "force"])
def test_out_never_replaces_the_scene_file_being_run(tmp_path, cli_here, spelling, force):
    scene = tmp_path / "own.toml"
    scene.write_text(SCENE)
    (tmp_path / "sub").mkdir()
    out = {"same": scene, "dotted": tmp_path / "sub" / ".." / "own.toml", "symlink": tmp_path / "link.toml",
           "hardlink": tmp_path / "hard.toml"}[spelling]
    if spelling == "symlink":
        out.symlink_to(scene)
    elif spelling == "hardlink":
        os.link(scene, out)
    # in this process but for one spelling (the refusal comes before any work: the same code path)
    run = cli if (spelling, force) == ("hardlink", True) else cli_here
    r = run("run", scene, "--out", out, *(["--force"] if force else []))
    one_error_line(r, "is the scene file being run: it is never replaced, not even with --force")
    assert scene.read_text() == SCENE


@pytest.mark.parametrize("case, message", [
    ("empty", "--out is empty"),
    ("folder", "is a folder"),
    ("missing-folder", "does not exist"),
    ("dangling-link", "is a symbolic link to a file that does not exist"),
    ("unwritable-folder", "is not writable"),
])
def test_out_is_checked_before_any_work(tmp_path, cli_here, case, message):
    """The output is refused before the scene is even looked up (an unknown scene would be the
    error otherwise) and before Warp starts (with --verbose Warp's first line is on stdout): in a
    fresh process for one case, in this one for the others (the same check, before any work)."""
    if case == "unwritable-folder":
        if os.geteuid() == 0:
            pytest.skip("root writes anywhere")
        (tmp_path / "ro").mkdir(mode=0o500)
    if case == "dangling-link":
        (tmp_path / "dangling.rrd").symlink_to(tmp_path / "nowhere.rrd")
    out = {"empty": "", "folder": tmp_path, "missing-folder": tmp_path / "no" / "x.rrd",
           "dangling-link": tmp_path / "dangling.rrd", "unwritable-folder": tmp_path / "ro" / "x.rrd"}[case]
    r = (cli if case == "folder" else cli_here)("run", "no-such-scene", "--out", out, "--verbose")
    one_error_line(r, message)
    assert r.stdout == ""  # no Warp banner (in the fresh process), no output: nothing was started
    assert not (tmp_path / "nowhere.rrd").exists()


def test_writing_to_a_device_is_not_replacing_it(tmp_path):
    r = cli("run", "rope", "--size", "4", "--steps", "2", "--out", os.devnull)
    assert r.returncode == 0 and "error" not in r.stderr, r.stderr


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_full_device_is_one_line_naming_the_file_and_the_cause():
    r = cli("run", "hanging-cloth", "--size", "4", "--steps", "50", "--every", "1", "--out", "/dev/full")
    line = one_error_line(r, "No space left on device")
    assert line.startswith("particledyn: error: cannot write") and "/dev/full" in line and "viewer" not in line
    assert r.stdout == ""


@pytest.mark.slow  # two fresh processes streaming to a hanging-up server (~4.5 s): a slow study
def test_rerun_logs_reach_the_terminal_only_with_verbose():
    """Streaming to something that is not a Rerun viewer (it accepts and hangs up) makes Rerun log
    errors of its own: by default only the command's line reaches the terminal; --verbose shows
    Rerun's lines too, so the quiet default is what keeps them off, not their absence."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(16)
        port = server.getsockname()[1]

        def hang_up():
            with contextlib.suppress(OSError):
                while True:
                    server.accept()[0].close()

        threading.Thread(target=hang_up, daemon=True).start()
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        quiet = cli("run", "rope", "--size", "4", "--steps", "3", "--connect", url)
        loud = cli("run", "rope", "--size", "4", "--steps", "3", "--connect", url, "--verbose")
    one_error_line(quiet, "")
    ours = [line for line in loud.stderr.splitlines() if line.startswith("particledyn:")]
    assert loud.returncode == 2 and len(ours) == 1, loud.stderr
    assert any("ERROR" in line or "WARN" in line for line in loud.stderr.splitlines() if line not in ours), loud.stderr




@pytest.mark.skipif(TINY_FS is None, reason="cannot mount a private tmpfs here (needs unshare and mount rights)")
def test_a_full_disk_stops_the_run_at_once(tmp_path):
    """A 64 KiB file system fills after a few hundred frames of a 8 x 8 cloth: the run stops there,
    not after simulating the 10^8 steps asked for."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    steps = 100_000_000
    command = (f"mount -t tmpfs -o size=64k tmpfs {mnt} && exec {sys.executable} -m particledyn run hanging-cloth "
               f"--size 8 --steps {steps} --every 1 --out {mnt / 'run.rrd'}")
    r = subprocess.run([*TINY_FS, "sh", "-c", command], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    line = one_error_line(r, f"{mnt / 'run.rrd'}: No space left on device")
    assert line.startswith("particledyn: error: cannot write")
    assert "viewer" not in line and r.stdout == ""
    stopped = int(re.search(r"the run stopped at step ([\d,]+)", line).group(1).replace(",", ""))
    assert 0 < stopped < steps // 1000


def test_bench_out_is_checked_before_the_benchmark_runs(tmp_path, cli_here):
    (tmp_path / "file").write_text("x")
    # the refusals in this process (before any work), the benchmark in a fresh one
    r = cli_here("bench", "throughput", "--sizes", "4", "--repeats", "1", "--steps", "2", "--out", tmp_path / "file")
    one_error_line(r, "is not a folder")
    assert r.stdout == ""  # no table: nothing ran
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "throughput.csv").write_text("earlier results")
    r = cli_here("bench", "throughput", "--sizes", "4", "--repeats", "1", "--steps", "2", "--out", tmp_path / "results")
    one_error_line(r, "already exists: add --force to replace it")
    assert (tmp_path / "results" / "throughput.csv").read_text() == "earlier results" and r.stdout == ""
    r = cli("bench", "throughput", "--sizes", "4", "--repeats", "1", "--steps", "2", "--solvers", "verlet",
            "--out", tmp_path / "results", "--force")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "results" / "throughput.csv").read_text().startswith("device")
