"""``particledyn sweep --device`` naming a device that is not there: one line, checked as ``run``
checks it, before Warp looks the device up (Warp's own "CUDA error" lines used to reach the
terminal before the error)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

from particledyn import cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("device,match", [("cuda:99", "--device cuda:99: no "), ("gpu", "--device 'gpu' is not a device")])
def test_a_missing_device_is_one_line(tmp_path, capfd, device, match):
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--steps", "2", "--quiet",
            "--out", str(tmp_path / "o"), "--device", device]
    assert cli.main(argv) == 2
    err = capfd.readouterr().err.strip().splitlines()  # (capfd: Warp's native lines too)
    assert len(err) == 1, err
    assert match in err[0], err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(wp.is_cuda_available(), reason="the machine has a CUDA device")
def test_cuda_without_a_gpu_prints_no_warp_lines(tmp_path):
    # a fresh process: Warp prints its "CUDA error ... a suitable driver entry point was not found"
    # lines on the first look-up of a CUDA device (once a process)
    out = subprocess.run([sys.executable, "-m", "particledyn", "sweep", "hanging-cloth", "--size", "4", "--worlds", "2",
                          "--steps", "2", "--quiet", "--out", str(tmp_path / "o"), "--device", "cuda"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == [
        "particledyn: error: --device cuda: no CUDA device is available on this machine (use --device cpu)"]
    assert not (tmp_path / "o").exists()
