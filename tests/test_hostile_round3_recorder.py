"""``pd.Recorder``'s remaining options given the wrong type or value: ``queue_size=0`` or ``-3`` and
``flush_every=0`` were clamped to 1 and ``queue_size=1.5`` truncated (in silence), ``queue_size="a"`` and
``flush_every=nan`` were ValueErrors from ``int()``, ``max_springs=-1`` was kept, ``color_range=5`` a
TypeError, ``body=None`` recorded under ``/world/None``, ``application_id=5`` a TypeError from Rerun
(and an ``Exception ignored`` traceback), ``open("x")`` an AttributeError. Each is now a SceneError
naming the option, before any file is touched. Also refused before the file: a system the recording cannot show
(``color_by="strain"`` without springs), a ``color_range`` without ``color_by``, and ``pd.record``'s step refused
before the first one; ``Recorder.run`` takes counts."""

import math

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


def system():
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    b.add_springs([0], [1], 10.0)
    return b.build(device="cpu")


@pytest.mark.parametrize("option,value,message", [
    ("queue_size", 0, "queue_size must be >= 1, got 0"),
    ("queue_size", -3, "queue_size must be >= 1, got -3"),
    ("queue_size", 1.5, "queue_size must be an integer, got 1.5"),
    ("queue_size", "a", "queue_size must be an integer, got 'a'"),
    ("flush_every", 0, "flush_every must be >= 1, got 0"),
    ("flush_every", math.nan, "flush_every must be an integer, got nan"),
    ("max_springs", -1, "max_springs must be >= 0, got -1"),
    ("max_springs", True, "max_springs must be an integer, got True"),
    ("color_range", 5, "color_range must be"),
    ("color_range", ("a", "b"), "color_range must be"),
    ("color_range", (0.0, math.inf), "color_range must be"),
    ("color_range", (1.0, 0.0), "color_range must be"),
    ("color_by", "mass", "color_by must be one of"),
    ("shading", "phong", "shading must be"),
    ("body", None, "body must be a name"),
    ("body", 5, "body must be a name"),
    ("application_id", 5, "application_id must be a string, got 5"),
    ("recording_id", 5, "recording_id must be a string, got 5"),
])
def test_an_option_of_the_wrong_type_or_value_is_refused_and_no_file_made(tmp_path, option, value, message):
    path = tmp_path / "run.rrd"
    with pytest.raises(pd.SceneError, match=rf"^Recorder: {message}"):
        pd.Recorder(path, system(), **{option: value})
    assert not path.exists()


def test_open_refuses_what_is_not_a_system(tmp_path):
    rec = pd.Recorder(tmp_path / "run.rrd")
    with pytest.raises(pd.SceneError, match="Recorder.open: system must be a ParticleSystem"):
        rec.open("x")
    rec.open(system())
    rec.log()
    rec.close()


def test_good_options_still_record(tmp_path):
    path = tmp_path / "run.rrd"
    with pd.Recorder(path, system(), queue_size=np.int64(2), flush_every=1, max_springs=0, color_by="speed",
                     color_range=(0, 1), body="rope", application_id="app", recording_id="r1") as rec:
        rec.log()
    assert rec.frame_count == 2 and path.read_bytes()[:4] == b"RRF2"


def test_a_system_the_recording_cannot_show_is_refused_before_the_file_is_touched(tmp_path):
    # color_by="strain" on a system without springs: the refusal came from open(), after the file was made, so
    # overwrite=True replaced an earlier recording with an empty one, and a new name was left as a stray file
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0))
    lone = b.build(device="cpu")
    kept = tmp_path / "kept.rrd"
    kept.write_bytes(b"an earlier recording")
    with pytest.raises(pd.SceneError, match="Recorder: color_by='strain' needs springs, and the system has none"):
        pd.Recorder(kept, lone, overwrite=True, color_by="strain")
    assert kept.read_bytes() == b"an earlier recording"
    with pytest.raises(pd.SceneError, match="color_by='strain' needs springs"):
        pd.Recorder(tmp_path / "new.rrd", lone, color_by="strain")
    assert not (tmp_path / "new.rrd").exists()


@pytest.mark.parametrize("steps,every,says", [(2.5, 1, "Recorder.run: steps must be an integer, got 2.5"),
                                              (-1, 1, "Recorder.run: steps must be >= 0, got -1"),
                                              (4, 1.5, "Recorder.run: every must be an integer, got 1.5"),
                                              (4, "2", "Recorder.run: every must be an integer, got '2'"),
                                              (4, 0, "Recorder.run: every must be >= 1, got 0")])
def test_recorder_run_takes_counts_only(tmp_path, steps, every, says):
    # (int() ran 2.5 steps as 2 and every=1.5 as 1, in silence; "2" and every=0 were ValueErrors)
    s = system()
    with pd.Recorder(tmp_path / "run.rrd", s) as rec:
        with pytest.raises(pd.SceneError, match=rf"^{says}"):
            rec.run(pd.Verlet(), 1e-3, steps, every=every)
        assert s.step_count == 0 and rec.frame_count == 1  # nothing stepped, only frame 0
        rec.run(pd.Verlet(), 1e-3, 5, every=2)
    assert s.step_count == 5 and rec.frame_count == 4  # frame 0, after 2, 4 and 5 steps


def test_a_color_range_without_color_by_is_refused(tmp_path):
    # (the scale was dropped, in silence: fixed colours)
    with pytest.raises(pd.SceneError, match=r"^Recorder: color_range sets the scale of color_by \('strain' or "
                                            r"'speed'\), and color_by is None"):
        pd.Recorder(tmp_path / "run.rrd", system(), color_range=(0.0, 1.0))
    assert not (tmp_path / "run.rrd").exists()


def test_pd_record_refused_before_the_first_step_touches_no_file(tmp_path):
    # (the recording was opened first: a refused dt left a frame-0 recording, or replaced an earlier one with it)
    s = small_cloth().build(device="cpu")
    with pytest.raises(pd.InstabilityError, match="refused before the first step"):
        pd.record(s, pd.Euler(), 0.5, 10, tmp_path / "new.rrd")
    with pytest.raises(pd.SceneError, match="record: time step dt 1e-300 s is below the smallest normal float32"):
        pd.record(s, pd.Euler(), 1e-300, 10, tmp_path / "new.rrd")
    assert not (tmp_path / "new.rrd").exists()
    kept = tmp_path / "kept.rrd"
    kept.write_bytes(b"an earlier recording")
    with pytest.raises(pd.InstabilityError):
        pd.record(s, pd.Euler(), 0.5, 10, kept, overwrite=True)
    assert kept.read_bytes() == b"an earlier recording"
    rec = pd.record(s, pd.Verlet(), 1e-3, 4, kept, every=2, overwrite=True)
    assert rec.frame_count == 3 and kept.read_bytes()[:4] == b"RRF2"
