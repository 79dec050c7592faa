"""The sweep table's ``blowup_time`` of a world that did not blow up is missing, not a number: an empty
cell in worlds.csv and a null in worlds.parquet (it was ``nan`` in both: a float that readers average,
plot or compare as if it were a time). A world that blew up keeps its time, which is the time of its
last good state plus one step (the oracle: its own steps and dt)."""

import csv

import numpy as np
import pytest

from particledyn import cli

ARGV = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "3", "--vary", "dt=5e-4:0.05:log", "--steps", "40",
        "--solver", "symplectic-euler", "--quiet", "--samples", "2"]


def run(tmp_path):
    out = tmp_path / "o"
    assert cli.main(ARGV + ["--out", str(out)]) == 0
    return out


def test_the_csv_cell_is_empty_for_a_world_that_did_not_blow_up(tmp_path):
    out = run(tmp_path)
    with open(out / "worlds.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["blew_up"] for r in rows] == ["False", "False", "True"]
    assert [r["blowup_time"] for r in rows[:2]] == ["", ""]
    assert "nan" not in (out / "worlds.csv").read_text().lower()
    dt = np.geomspace(5e-4, 0.05, 3)[2]
    assert float(rows[2]["blowup_time"]) == pytest.approx(int(rows[2]["blowup_step"]) * dt, rel=1e-9)


def test_the_parquet_value_is_null_for_a_world_that_did_not_blow_up(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = run(tmp_path)
    table = pq.read_table(out / "worlds.parquet")
    times = table.column("blowup_time")
    assert str(times.type) == "double"
    assert times.to_pylist()[:2] == [None, None] and times.null_count == 2
    assert times.to_pylist()[2] == pytest.approx(table.column("blowup_step").to_pylist()[2]
                                                 * np.geomspace(5e-4, 0.05, 3)[2], rel=1e-9)


def test_no_world_blew_up_the_column_is_still_a_float_column_of_nulls(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "calm"
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", "2", "--vary", "drag=0:1", "--steps", "2",
            "--solver", "symplectic-euler", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    times = pq.read_table(out / "worlds.parquet").column("blowup_time")
    assert str(times.type) == "double" and times.null_count == 2
