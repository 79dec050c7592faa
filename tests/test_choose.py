"""The scene chooser (particledyn/scenes: choose) with the multigrid's cost: its picks by size, and
fixed step counts and durations honoured in the choice and its words."""

import pytest

import particledyn as pd
from particledyn.scenes import FRAME_DT, choose, get_scene

SCENE = get_scene("hanging-cloth")


def _system(size):
    return SCENE.builder(size=size).build(device="cpu")


@pytest.fixture(scope="module")
def fine():
    return _system(256)


# size -> (solver, dt, preconditioner): the table in docs/solvers.md
PICKS = {16: ("verlet", None, None), 64: ("verlet", None, None),
         256: ("implicit-euler", FRAME_DT, "multigrid")}


@pytest.mark.parametrize("size", sorted(PICKS))
def test_picks_by_size(size, fine):
    system = fine if size == 256 else _system(size)
    choice = choose(SCENE, system)
    solver, dt, preconditioner = PICKS[size]
    assert choice.solver.name == solver
    if dt is not None:
        assert choice.dt == pytest.approx(dt)
    assert choice.preconditioner == preconditioner
    if preconditioner == "multigrid":
        assert choice.iterations <= 40
        assert choice.solver.uses_multigrid(system, choice.dt)  # the solver runs what the choice costed
        assert "multigrid" in choice.reason and f"{round(2.0 / FRAME_DT)} steps" in choice.reason


def test_a_fixed_step_count_is_honoured(fine):
    # not refused, the scene's solver kept, the reason counting the given steps (not the duration's)
    choice = choose(SCENE, fine, "verlet", steps=2000)
    assert choice.solver.name == "verlet"
    assert "2,000 steps" in choice.reason and "for 2 s" not in choice.reason
    assert choose(SCENE, fine, steps=2000).solver.name == "verlet"  # the work is fixed: no switch


def test_refusal_advice_is_true(fine):
    with pytest.raises(pd.SceneError) as refused:
        choose(SCENE, fine, "verlet")
    words = str(refused.value)
    assert "at most" in words
    shorter = float(words.split("a duration of at most ")[1].split(" s")[0])
    assert choose(SCENE, fine, "verlet", duration=shorter).solver.name == "verlet"  # the advice works
    assert choose(SCENE, fine, "verlet", duration=1.05 * shorter + 1e-3, steps=10).solver.name == "verlet"


def test_duration_is_in_the_words():
    choice = choose(SCENE, _system(64), "verlet", duration=3.0)
    assert "for 3 s" in choice.reason and "for 2 s" not in choice.reason
    choice = choose(SCENE, _system(128), duration=3.0)
    assert "for 3 s" in choice.reason and "180 steps" in choice.reason
