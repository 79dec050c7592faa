"""``pd.Recorder(..., queue_size=10**9)``: the count was checked for >= 1 only, and the recording's open
allocated queue_size + 1 copies of the state and its drawing at once: the process was killed for memory
(the kernel's OOM killer: no error, no file). Now queue_size is at most ``MAX_QUEUE`` (1024), and copies
that would take more than half of the machine's memory are refused by name before they are made."""

import pytest

import particledyn as pd
from hostile import small_cloth
from particledyn import validate
from particledyn.recorder import recorder as recorder_module


@pytest.mark.parametrize("size", [10**9, recorder_module.MAX_QUEUE + 1])
def test_a_queue_beyond_the_most_is_refused(tmp_path, size):
    path = tmp_path / "run.rrd"
    with pytest.raises(pd.SceneError, match=rf"^Recorder: queue_size must be <= 1024, got {size}$"):
        pd.Recorder(path, small_cloth().build(device="cpu"), queue_size=size)
    assert not path.exists()


def test_copies_beyond_half_the_memory_are_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(validate, "physical_memory", lambda: 2_000_000)  # (a 2 MB machine)
    with pytest.raises(pd.SceneError, match=r"^Recorder: queue_size = 1024: 1025 copies of the state and its drawing "
                                            r"need about .* GB, more than half of the 0\.002 GB of memory"):
        pd.Recorder(tmp_path / "run.rrd", small_cloth().build(device="cpu"), queue_size=1024)


def test_the_most_frames_in_flight_record(tmp_path):
    rec = pd.Recorder(tmp_path / "run.rrd", small_cloth().build(device="cpu"), queue_size=recorder_module.MAX_QUEUE)
    rec.run(pd.Verlet(), 1e-3, 3)
    rec.close()
    assert rec.frame_count == 4
