"""``--out`` names a Rerun recording: a name that does not end in ``.rrd`` (``cloth.txt``) is refused in
one line naming ``--force`` before any work, and written with ``--force``; a device is fine."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from particledyn import SceneError
from particledyn.cli.paths import check_output_path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, RERUN_ANALYTICS="0")


def cli(*args):
    return subprocess.run([sys.executable, "-m", "particledyn", *map(str, args)], capture_output=True, text=True,
                          env=ENV, timeout=300, cwd=ROOT)


@pytest.mark.parametrize("name", ["cloth.txt", "cloth", "cloth.rrd.bak"])
def test_a_name_without_rrd_is_refused_unless_force(tmp_path, name):
    with pytest.raises(SceneError, match=r"does not end in \.rrd.*--force"):
        check_output_path(tmp_path / name, suffix=".rrd")
    assert check_output_path(tmp_path / name, suffix=".rrd", force=True) == tmp_path / name
    assert check_output_path(tmp_path / "CLOTH.RRD", suffix=".rrd") == tmp_path / "CLOTH.RRD"
    assert check_output_path(os.devnull, suffix=".rrd") == Path(os.devnull)


def test_the_cli_refuses_out_txt_before_any_work_and_writes_it_with_force(tmp_path, cli_here):
    out = tmp_path / "cloth.txt"
    # the refusal in this process (before any work; refusals in a fresh process: test_cli.py), the
    # recording in a fresh one
    r = cli_here("run", "rope", "--size", "4", "--steps", "2", "--out", out)
    assert r.returncode == 2 and r.stdout == "", (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("particledyn: error: --out ") and "--force" in lines[0], lines
    assert "cloth.rrd" in lines[0] and not out.exists()
    forced = cli("run", "rope", "--size", "4", "--steps", "2", "--out", out, "--force")
    assert forced.returncode == 0, forced.stderr
    assert out.stat().st_size > 0
