"""``vary={"friction": ...}`` (and ``restitution``; ``particledyn sweep drape --vary friction=0:1``) set
the planes' coefficient only: a scene with shape colliders beside its planes (drape: a floor plane, a
table box and a sphere) kept the shapes' own, in silence, so every world slid off the table alike and the
table's friction the sweep seemed to vary never changed. Now it is refused, naming the shapes; a scene
whose only colliders are planes varies as before."""

import pytest

import particledyn as pd
import particledyn.cli as cli
from hostile import one_error_line


def _on_a_box_and_a_floor():
    b = pd.Builder()
    b.add_particle((0.0, 0.5, 0.0), velocity=(1.0, 0.0, 0.0), mass=1.0)
    b.add_box((0.0, 0.2, 0.0), (0.6, 0.2, 0.5), restitution=0.0, friction=0.5)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.0, friction=0.5)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("key", ["friction", "restitution"])
def test_a_shape_beside_the_planes_is_refused(key):
    with pytest.raises(pd.SceneError, match=rf"vary '{key}' varies the planes' {key} only, and the scene's "
                                            r"other colliders \(box 0\) would keep theirs"):
        pd.Batch(_on_a_box_and_a_floor(), 2, vary={key: [0.0, 1.0]}, device="cpu")


def test_the_sweep_of_drape_is_refused(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "drape", "--size", "4", "--worlds", "2", "--vary", "friction=0:1", "--steps", "2",
                     "--out", str(out), "-q"]) == 2
    line = one_error_line(capsys)
    assert "vary 'friction' varies the planes' friction only" in line and "box 0, sphere 0" in line, line
    assert not (out / "worlds.csv").exists()


def test_planes_alone_still_vary():
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), velocity=(1.0, 0.0, 0.0), mass=1.0)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.0, friction=0.5)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    batch = pd.Batch(b, 2, vary={"friction": [0.0, 1.0]}, device="cpu", precision="float64")
    batch.run("symplectic-euler", 1e-3, 50)
    slid = batch.positions(0)[0, 0], batch.positions(1)[0, 0]
    assert slid[0] == pytest.approx(0.05, rel=1e-9)  # no friction: x = v t
    assert slid[1] < slid[0]
