"""The examples with ``--device cuda`` on a machine without a GPU: Warp's own lines ("Warp CUDA error: Function
cuCtxGetCurrent_f: ...", "Warp CUDA error 36 ...") came before the example's one-line error, as they did on the
command line before it checked the device; now the lookup is quiet unless ``--verbose``."""

import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(wp.is_cuda_available(), reason="a CUDA device is present")
@pytest.mark.parametrize("device", ["cuda", "cuda:0"])
def test_cuda_without_a_gpu_is_the_examples_one_line_error(device):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "rope.py"), "--device", device, "--num-frames", "1",
                        "--out", ""], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip() == f"error: device {device!r} is not available (available: cpu)", r.stderr
