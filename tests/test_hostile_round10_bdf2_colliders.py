"""BDF2 restarts its two-step history after every step of a scene with colliders, so every step is a
backward Euler step (docs/solvers.md). ``particledyn run`` of such a scene with bdf2 said nothing of it:
the summary blamed "BDF2's numerical damping" (far less than backward Euler's) for the energy lost, of a
run that took none of BDF2's steps. Now the summary counts the backward Euler steps and names the
damping that acted; ``interact --solver bdf2`` (the sandbox's floor is a collider: backward Euler under
bdf2's name) is refused."""

import numpy as np
import pytest

import particledyn as pd
import particledyn.cli as cli
from hostile import one_error_line

SCENE = """
[scene]
solver = "bdf2"
dt = 1e-3
steps = 30
[[particles]]
positions = [[0, 1, 0], [0.5, 1, 0]]
chain = { stiffness = 100 }
[[planes]]
normal = [0, 1, 0]
[[forces]]
type = "gravity"
"""


def _system():
    b = pd.Builder()
    b.add_particle((0, 1, 0), mass=1.0)
    b.add_particle((0.5, 1, 0), mass=1.0)
    b.add_springs([0], [1], 100.0)
    b.add_force(pd.Gravity((0, -9.81, 0)))
    b.add_plane((0, 0, 0), (0, 1, 0))
    return b.build(device="cpu", precision="float64")


def test_with_a_collider_every_bdf2_step_is_backward_euler():  # the oracle: implicit Euler's own bits
    a, b = _system(), _system()
    bdf2 = pd.make_solver("bdf2")
    a.run(bdf2, 1e-3, 30)
    b.run(pd.make_solver("implicit-euler"), 1e-3, 30)
    assert np.array_equal(a.positions(), b.positions())
    assert bdf2.restarts == 30


def test_the_summary_says_so(tmp_path, capsys):
    path = tmp_path / "floor.toml"
    path.write_text(SCENE)
    assert cli.main(["run", str(path)]) == 0
    out = capsys.readouterr().out
    assert ("bdf2 history     30 of 30 steps were backward Euler steps: the scene's colliders restart the "
            "two-step history every step") in out, out
    assert "BDF2's numerical damping" not in out
    assert "implicit Euler's numerical damping" in out


def test_without_colliders_the_summary_is_as_before(capsys):
    assert cli.main(["run", "rope", "--size", "4", "--steps", "5", "--solver", "bdf2"]) == 0
    out = capsys.readouterr().out
    assert "bdf2 history" not in out and "BDF2's numerical damping" in out


@pytest.mark.parametrize("name", ["bdf2", "BDF2"])
def test_interact_refuses_bdf2(name, capsys):
    assert cli.main(["interact", "--solver", name, "--max-frames", "1", "--port", "0"]) == 2
    line = one_error_line(capsys)
    assert f"interact --solver {name}" in line and "backward Euler" in line and "implicit-euler" in line, line
