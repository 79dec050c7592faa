"""The library's frame loop (``particledyn.loop.frame_loop`` and ``simulate``, which the command line, ``Recorder.run``
and the examples share) given counts that are not integers: ``int()`` ran ``steps=2.5`` as 2 and ``every=1.5`` as 1,
``every=0`` and ``-2`` were clamped to 1, in silence; ``"3"`` was a ValueError. Now each is a SceneError naming it."""

import pytest

import particledyn as pd
from particledyn.loop import frame_loop, simulate
from hostile import small_cloth


@pytest.mark.parametrize("steps,every,says", [(2.5, 1, "frame_loop: steps must be an integer, got 2.5"),
                                              ("3", 1, "frame_loop: steps must be an integer, got '3'"),
                                              (-1, 1, "frame_loop: steps must be >= 0, got -1"),
                                              (4, 1.5, "frame_loop: every must be an integer, got 1.5"),
                                              (4, 0, "frame_loop: every must be >= 1, got 0"),
                                              (4, -2, "frame_loop: every must be >= 1, got -2")])
def test_counts_that_are_not_counts_are_refused(steps, every, says):
    taken = []
    with pytest.raises(pd.SceneError, match=rf"^{says}"):
        frame_loop(taken.append, steps, every=every)
    assert taken == []
    system = small_cloth().build(device="cpu")
    with pytest.raises(pd.SceneError, match=rf"^{says}"):
        simulate(system, pd.Verlet(), 1e-3, steps, every=every)
    assert system.step_count == 0


def test_the_frames_are_after_every_k_steps_and_after_the_last():
    taken, frames = [], []
    frame_loop(taken.append, 5, every=2, frame=lambda: frames.append(sum(taken)))
    assert sum(taken) == 5 and frames == [2, 4, 5]
