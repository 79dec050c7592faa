"""``pd.Recorder`` flags given as strings or numbers: ``overwrite="no"`` (truthy) used to replace an
existing recording; now every flag (overwrite, spawn, energy, springs) takes True or False only,
refused by name before any file is touched."""

import pytest

import particledyn as pd


def system():
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    b.add_springs([0], [1], 10.0)
    return b.build(device="cpu")


@pytest.mark.parametrize("flag,value", [("overwrite", "no"), ("overwrite", "false"), ("overwrite", 1),
                                        ("spawn", "false"), ("energy", "no"), ("springs", "false")])
def test_a_flag_that_is_not_a_boolean_is_refused_and_the_file_kept(tmp_path, flag, value):
    path = tmp_path / "kept.rrd"
    path.write_bytes(b"an earlier recording")
    with pytest.raises(pd.SceneError, match=rf"Recorder: {flag} must be true or false, got {value!r}"):
        pd.Recorder(path, system(), **{flag: value, **({} if flag == "overwrite" else {"overwrite": True})})
    assert path.read_bytes() == b"an earlier recording"


def test_overwrite_true_still_replaces_and_false_refuses(tmp_path):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"old")
    with pytest.raises(pd.RecordingError, match="already exists"):
        pd.Recorder(path, system(), overwrite=False)
    with pd.Recorder(path, system(), overwrite=True) as rec:
        rec.log()
    assert path.read_bytes()[:4] == b"RRF2"  # a Rerun file replaced it
