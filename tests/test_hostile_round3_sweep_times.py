"""``sweep --vary dt=... --record``: every world's frames were stamped with the first recorded world's time, so a
world stepping twice as long a dt showed at half its time on the ``sim_time`` timeline, in silence. Each world's
frames now carry its own time."""

import datetime

import pytest

from particledyn import cli

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402


def times_of(path, entity):
    store = RrdReader(str(path)).store()
    out = []
    for chunk in store.stream().filter(content=entity, components="Points3D:positions").to_chunks():
        rb = chunk.to_record_batch()
        if "sim_time" in rb.schema.names:
            out += [t / datetime.timedelta(seconds=1) for t in rb.column("sim_time").to_pylist()]
    return sorted(out)


def test_each_recorded_world_carries_its_own_time(tmp_path):
    argv = ["sweep", "hanging-cloth", "--size", "3", "--worlds", "2", "--vary", "dt=1e-3:2e-3", "--steps", "4",
            "--samples", "2", "--record", "0,1", "--out", str(tmp_path / "o"), "--quiet"]
    assert cli.main(argv) == 0
    path = tmp_path / "o" / "worlds.rrd"
    assert times_of(path, "/world/0/particles") == pytest.approx([0.0, 2e-3, 4e-3])  # 2 and 4 steps of 1 ms
    assert times_of(path, "/world/1/particles") == pytest.approx([0.0, 4e-3, 8e-3])  # 2 and 4 steps of 2 ms
