"""Hostile round 7: a batch's totals over its worlds (worlds x particles, worlds x springs) beyond the
32-bit indices its kernels and launches use were not checked: on a machine whose memory holds the
worlds, a batch of 2^31 world-particles was made and indexed past int32. It is now a SceneError
naming the counts, before any array is made (``pd.Batch``, ``particledyn sweep``).

The machine's memory is faked as a petabyte and the limit lowered to a few hundred (so that the
count, not the memory estimate, refuses, and no test allocates gigabytes if the check regressed)."""

import tracemalloc

import pytest

import particledyn as pd
from particledyn import validate


@pytest.fixture
def small_limits(monkeypatch):
    monkeypatch.setattr(validate, "physical_memory", lambda: 10**15)
    monkeypatch.setattr(validate, "MAX_SLOTS", 400)


def _cloth():  # 16 particles, 24 structural springs
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.1, shear=False, bend=False)
    return b


def test_the_limit_is_int32():
    assert validate.MAX_SLOTS == 2**31 - 1


def test_worlds_times_particles_beyond_the_limit_is_refused_by_name(small_limits):
    b = _cloth()
    assert (b.particle_count, b.spring_count) == (16, 24)
    with pytest.raises(pd.SceneError):  # (the modules a batch imports, loaded before the count)
        pd.Batch(b, 100)
    tracemalloc.start()
    try:
        with pytest.raises(pd.SceneError) as got:
            pd.Batch(b, 26)  # 416 particles
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "26 worlds x 16 particles = 416 particles in all, more than the 400 a batch holds" in str(got.value)
    assert peak < 1_000_000


def test_worlds_times_springs_beyond_the_limit_is_refused_by_name(small_limits):
    with pytest.raises(pd.SceneError, match="17 worlds x 24 springs = 408 springs in all, more than the 400"):
        pd.Batch(_cloth(), 17)
    assert pd.Batch(_cloth(), 16).world_count == 16  # 384 springs, 256 particles: at the limit it runs


def test_the_sweep_refuses_it_in_one_line(small_limits, capsys, tmp_path):
    from particledyn import cli

    assert cli.main(["sweep", "hanging-cloth", "--size", "4", "--worlds", "30", "--steps", "1",
                     "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not (tmp_path / "out").exists()
    assert "30 worlds x 16 particles = 480 particles in all" in err[0]



def test_split_over_devices_each_shard_is_counted(small_limits):
    with pytest.raises(pd.SceneError, match=r"26 worlds of 16 particles \(a shard of 51 on 2 devices\): 26 worlds x 16"):
        pd.Batch(_cloth(), 51, devices=["cpu", "cpu"])
    batch = pd.Batch(_cloth(), 32, devices=["cpu", "cpu"])  # 16 a shard: 256 particles, 384 springs each
    assert [s.world_count for s in batch.shards] == [16, 16]
