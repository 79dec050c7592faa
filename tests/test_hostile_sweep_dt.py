"""``particledyn sweep`` steps the precision cannot hold: ``--dt`` (or a ``--vary dt`` world) below
its smallest normal number or beyond its range is refused as ``run`` refuses it, in one line,
before any folder is made (float32 used to take dt = 1e-300 and run its worlds at a step rounded
to zero, in silence, and dt = 1e300 as an infinite one)."""

import pytest

from particledyn import cli
from hostile import one_error_line

BASE = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--steps", "2", "--solver", "symplectic-euler",
        "--quiet"]



@pytest.mark.parametrize("extra,match", [
    (["--dt", "1e-320"], "--dt 1e-320 s is below the smallest normal float32 number"),
    (["--dt", "1e300"], "--dt 1e+300 s is beyond the float32 range"),
    (["--vary", "dt=1e-300:1e-3:log"], "--vary dt: world 0: 1e-300 s is below the smallest normal float32 number"),
    (["--vary", "dt=1e-3:1e300:log"], "--vary dt: world 1: 1e+300 s is beyond the float32 range"),
])
def test_a_step_float32_cannot_hold_is_refused(tmp_path, capsys, extra, match):
    assert cli.main(BASE + ["--out", str(tmp_path / "o")] + extra) == 2
    assert match in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_float64_holds_them(tmp_path):
    out = tmp_path / "o"
    assert cli.main(BASE + ["--out", str(out), "--precision", "float64", "--vary", "dt=1e-300:1e-3:log"]) == 0
    rows = (out / "worlds.csv").read_text().splitlines()
    assert rows[1].split(",")[1] == "1e-300" and len(rows) == 3
