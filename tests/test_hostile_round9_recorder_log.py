"""``Recorder.log(system)`` given what is not the recording's kind of system. A string or a number was an
AttributeError (``'str' object has no attribute 'particle_count'``); a system of another precision was
Warp's RuntimeError ("Incompatible array data types") from the copy into the recording's buffers, which
kept the buffer it had taken: after ``queue_size + 1`` such calls every later ``log()`` waited for a free
buffer for ever. Now each is a SceneError naming the argument, before a buffer is taken; another system
of the same particles, precision and device is still logged (its state, as before)."""

import threading

import numpy as np
import pytest

RrdReader = pytest.importorskip("rerun.chunk").RrdReader  # (Rerun: where the recorder's tests run)

import particledyn as pd
from hostile import small_cloth


def recording(tmp_path):
    return pd.Recorder(tmp_path / "run.rrd", small_cloth().build(device="cpu"), queue_size=1)


@pytest.mark.parametrize("other,says", [
    ("x", r"Recorder\.log: system must be a ParticleSystem \(from Builder\.build\(\)\), got 'x'"),
    (5, r"Recorder\.log: system must be a ParticleSystem"),
])
def test_what_is_no_system_is_refused_by_name(tmp_path, other, says):
    rec = recording(tmp_path)
    with pytest.raises(pd.SceneError, match=says):
        rec.log(other)
    rec.close()


def test_another_precision_is_refused_and_logging_goes_on(tmp_path):
    rec = recording(tmp_path)
    other = small_cloth().build(device="cpu", precision="float64")
    for _ in range(4):  # (more than the recording's buffers: queue_size + 1 = 2)
        with pytest.raises(pd.SceneError, match=r"Recorder\.log: the system is float64 on cpu, the recording's "
                                                r"float32 on cpu"):
            rec.log(other)
    done = threading.Event()
    worker = threading.Thread(target=lambda: (rec.log(), rec.close(), done.set()), daemon=True)
    worker.start()
    worker.join(60)
    assert done.is_set(), "log() waited for a buffer the refused calls kept"
    assert rec.frame_count == 2


def test_another_system_of_the_same_kind_is_logged(tmp_path):
    rec = recording(tmp_path)
    other = small_cloth().build(device="cpu")
    other.run(pd.Verlet(), 1e-3, 5)
    rec.log(other)
    rec.close()
    store = RrdReader(str(tmp_path / "run.rrd")).store()
    frames = {}
    for chunk in store.stream().filter(content="/world/body/particles", components="Points3D:positions").to_chunks():
        if not chunk.is_static:
            batch = chunk.to_record_batch()
            for frame, pos in zip(batch.column("frame").to_pylist(), batch.column("Points3D:positions").to_pylist()):
                frames[frame] = np.asarray(pos)
    assert np.allclose(frames[1], other.positions(), atol=0)
