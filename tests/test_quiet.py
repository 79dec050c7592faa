"""Quiet by default: the README's Python examples print only what they print themselves (no Warp
banner, no module-load lines, no missing-driver warning), and Warp's messages come back on request."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest


ROOT = Path(__file__).resolve().parents[1]


def readme_block(heading: str) -> str:
    """The first ```python block after ``heading`` in the README."""
    text = (ROOT / "README.md").read_text()
    after = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", after, re.S).group(1)


def run_script(code: str, tmp_path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), RERUN_ANALYTICS="0")
    env.pop("RUST_LOG", None)
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)


SCRIPT = """
import particledyn as pd

b = pd.Builder()
grid = b.add_cloth_grid(8, 8, 0.02, origin=(0, 1, 0), mass=0.01, stiffness=500.0, damping=0.05)
b.nail(grid[0])
b.add_force(pd.Gravity((0, -9.81, 0)))
system = b.build(device="cpu", precision="float32")
solver = pd.RK4()
print("largest stable dt:", system.max_stable_dt(solver))
system.run(solver, 1e-3, 10)
print(system.time, system.positions().shape)
"""


# a fresh process compiling its own cloth's RK4 step (~5 s): a slow study; the README's recording
# example (a fresh process too) prints nothing below by default
@pytest.mark.slow
def test_a_script_prints_only_its_own_lines(tmp_path):
    r = run_script(SCRIPT, tmp_path)  # nothing special done to be quiet
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 2 and lines[0].startswith("largest stable dt:"), r.stdout
    assert r.stderr == ""
    assert "Warp" not in r.stdout and "Module" not in r.stdout


def test_the_readme_recording_example_prints_nothing(tmp_path):
    code = readme_block("## Recording from Python").replace("pd.init_warp()", "pass")  # quiet without it too
    r = run_script(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    assert (tmp_path / "run.rrd").stat().st_size > 0


# a fresh process (~4 s): a slow study; test_cli.py::test_warp_is_quiet_unless_verbose shows the banner
# through --verbose, which calls the same init_warp(verbose=True)
@pytest.mark.slow
def test_warp_speaks_when_asked(tmp_path):
    code = ("import particledyn as pd\npd.init_warp(verbose=True)\nb = pd.Builder()\nb.add_particle((0, 0, 0))\n"
            "b.build().run(pd.Euler(), 1e-3, 1)\n")
    r = run_script(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Warp " in r.stdout + r.stderr and "initialized" in r.stdout


def test_init_warp_is_in_help():
    import pydoc

    import particledyn as pd

    assert "init_warp" in pd.__all__ and "init_warp" in pydoc.render_doc(pd)
