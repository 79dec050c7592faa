"""The stiff-cloth example with a step that is not a finite number > 0: a usage error (exit status 2),
not a ValueError traceback (NaN) or a SceneError traceback (a negative dt)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def example():
    spec = importlib.util.spec_from_file_location("stiff_cloth_example", ROOT / "examples" / "stiff_cloth.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("dt", ["nan", "-1", "0", "inf", "x"])
def test_a_bad_dt_is_a_usage_error(capsys, dt):
    with pytest.raises(SystemExit) as info:
        example().main(["--size", "4", "--num-frames", "1", "--dt", dt])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --dt:" in err and "Traceback" not in err


def test_bouncing_balls_refuses_a_negative_seed():
    # before: NumPy's "expected non-negative integer" ValueError, a traceback
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(ROOT / "examples" / "bouncing_balls.py"), "--seed", "-1", "--out", ""],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "argument --seed: --seed must be >= 0, got -1" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("device", ["gpu", "cuda:99"])
def test_an_unknown_device_is_the_examples_one_line_error(device):
    # before: Warp's "Invalid device identifier" ValueError, a traceback
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(ROOT / "examples" / "rope.py"), "--device", device, "--num-frames", "1",
                        "--out", ""], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip() == f"error: device {device!r} is not available (available: cpu)" or \
        (r.stderr.strip().startswith(f"error: device {device!r} is not available") and "\n" not in r.stderr.strip())
