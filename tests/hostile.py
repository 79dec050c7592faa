"""Helpers the hostile-input tests share: a private tiny file system (a full disk on demand), the one error
line a refused command writes, and a small nailed cloth."""

import shutil
import subprocess
import sys

import particledyn as pd


def tiny_filesystem_runner():
    """A command prefix that runs a shell in a private mount namespace (so a tiny tmpfs can be mounted
    without touching the machine), or None where that is not allowed."""
    unshare = shutil.which("unshare")
    if unshare is None or not sys.platform.startswith("linux"):
        return None
    for prefix in ([unshare, "-m"], [unshare, "-rm"]):
        probe = subprocess.run([*prefix, "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"], capture_output=True)
        if probe.returncode == 0:
            return prefix
    return None


#: tiny_filesystem_runner(), found once.
TINY_FS = tiny_filesystem_runner()


def one_error_line(capsys) -> str:
    """The one line a refused command wrote to stderr (never an internal error)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "internal error" not in err[0], err[0]
    return err[0]


def small_cloth() -> pd.Builder:
    """A 3 x 3 cloth nailed along one row, under gravity."""
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=100.0, damping=0.01)
    b.nail(g[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


def two_particles() -> pd.Builder:
    """Two free particles 1 m apart, 1 kg each, nothing else: a builder the refusals' tests start from."""
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1, 0, 0), mass=1.0)
    return b


class BenchStarted(Exception):
    """Raised where a bench command would have started its work (:func:`stop_bench_work`)."""


def stop_bench_work(monkeypatch) -> None:
    """``particledyn bench`` raises :class:`BenchStarted` where its studies would start (the work-precision
    study and the stability limits), so a test sees whether a command got that far without the work."""
    import particledyn.bench as bench

    def started(*_args, **_kwargs):
        raise BenchStarted

    monkeypatch.setattr(bench, "work_precision", started)
    monkeypatch.setattr(bench, "stability_limits", started)
