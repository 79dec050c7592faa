"""``particledyn sweep --record-grid RxC`` naming more worlds than the sweep has, and ``--record``
lists with an empty item: one line and exit status 2, before any folder is made (they used to be
clamped to the worlds there are, and the empty items skipped, in silence)."""

import pytest

from particledyn import cli
from hostile import one_error_line

ARGS = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "4", "--vary", "stiffness_scale=1:2", "--steps", "2",
        "--solver", "symplectic-euler", "--quiet"]



@pytest.mark.parametrize("option,value,match", [
    ("--record-grid", "3x3", "--record-grid 3x3: 9 worlds, but the sweep has 4"),
    ("--record-grid", "5x1", "--record-grid 5x1: 5 worlds, but the sweep has 4"),
    ("--record", "0,,1", "--record '0,,1': expected world indices"),
    ("--record", "0,1,", "--record '0,1,': expected world indices"),
])
def test_a_record_choice_beyond_the_worlds_or_with_an_empty_item_is_refused(tmp_path, capsys, option, value, match):
    assert cli.main(ARGS + ["--out", str(tmp_path / "o"), option, value]) == 2
    assert match in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_a_grid_of_exactly_the_worlds_records(tmp_path):
    assert cli.main(ARGS + ["--out", str(tmp_path / "o"), "--record-grid", "2x2", "--samples", "1"]) == 0
    assert (tmp_path / "o" / "worlds.rrd").stat().st_size > 0
