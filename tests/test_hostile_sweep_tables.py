"""``particledyn sweep``'s tables are written whole or not at all: a write that fails half-way (a full
disk) used to leave a truncated worlds.csv under its final name, a table of fewer worlds that reads
as a whole one; now the earlier table (``--force``) stays as it was and no partial file is left."""

import csv
import errno

import particledyn.sweep as sweep
from particledyn import cli

ARGS = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "3", "--vary", "stiffness_scale=1:2", "--steps", "2",
        "--solver", "symplectic-euler", "--quiet", "--force"]


class _FullDisk:
    """csv's writer, failing with ENOSPC after the header and one row."""

    def __init__(self, f):
        self.inner = csv.writer(f)

    def writerow(self, row):
        self.inner.writerow(row)

    def writerows(self, rows):
        self.inner.writerow(next(iter(rows)))
        raise OSError(errno.ENOSPC, "No space left on device")


class _FakeCsv:
    writer = _FullDisk


def test_a_write_that_fails_half_way_leaves_the_earlier_table(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    assert cli.main(ARGS + ["--out", str(out), "--vary", "drag=0:1"]) == 0
    earlier = (out / "worlds.csv").read_text()
    assert len(earlier.splitlines()) == 4  # header and 3 worlds
    monkeypatch.setattr(sweep, "csv", _FakeCsv)
    assert cli.main(ARGS + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write the table (No space left on device" in err[0], err
    assert (out / "worlds.csv").read_text() == earlier  # whole, not a truncated new one
    assert sorted(p.name for p in out.iterdir()) == ["worlds.csv", "worlds.parquet"]  # no partial file


def test_a_fresh_folder_gets_no_table_when_the_write_fails(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep, "csv", _FakeCsv)
    out = tmp_path / "o"
    assert cli.main(ARGS + ["--out", str(out)]) == 2
    assert list(out.iterdir()) == []
