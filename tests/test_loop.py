"""The library's frame loop (``particledyn.loop``), used by the command line, ``Recorder.run`` and
``pd.examples.run``: frames after every ``every`` steps and after the last, the first step alone
(it includes compiling), and the same states as one ``solver.step`` at a time."""

import argparse
import time

import numpy as np
import pytest

import particledyn as pd
import particledyn.loop as loop
from particledyn.loop import frame_loop, simulate
from particledyn.scenes import get_scene


def _schedule(steps, every, *, frames=True):
    calls, at = [], []
    done = [0]

    def advance(n):
        calls.append(n)
        done[0] += n

    first = frame_loop(advance, steps, every=every, frame=(lambda: at.append(done[0])) if frames else None)
    return calls, at, first


@pytest.mark.parametrize("steps, every", [(10, 3), (9, 3), (1, 5), (7, 1), (5, 10)])
def test_frames_after_every_k_steps_and_after_the_last(steps, every):
    calls, at, first = _schedule(steps, every)
    expected = sorted({k for k in range(every, steps + 1, every)} | {steps})
    assert at == expected
    assert calls[0] == 1 and sum(calls) == steps and first >= 0.0


def test_without_frames_calls_grow_while_they_are_quick(monkeypatch):
    monkeypatch.setattr(loop, "RESPONSIVE_SECONDS", 1e9)  # every call counts as quick
    calls, _, _ = _schedule(1 + 2 + 4 + 8 + 16, 1, frames=False)
    assert calls == [1, 1, 2, 4, 8, 15]  # doubling, the last cut at the end (targets multiples of every)


def test_the_first_step_is_timed_alone():
    def advance(n):
        time.sleep(0.05 if n == 1 and not seen else 0.0)
        seen.append(n)

    seen = []
    first = frame_loop(advance, 5, every=2, frame=lambda: None)
    assert seen[0] == 1 and 0.04 <= first < 1.0


def test_check_can_end_the_loop():
    class Stop(Exception):
        pass

    done = []

    def check():
        if len(done) == 2:
            raise Stop

    with pytest.raises(Stop):
        frame_loop(done.append, 100, every=10, frame=lambda: None, check=check)
    assert done == [1, 9]  # the first step, then up to the first frame


def test_simulate_reaches_the_states_of_one_step_at_a_time():
    sc = get_scene("rope")
    a = sc.builder(5, 0).build(device="cpu", precision="float64")
    b = sc.builder(5, 0).build(device="cpu", precision="float64")
    frames = []

    class Frames:  # what simulate needs of a recorder
        log_seconds, frame_count = 0.0, 0

        def log(self, system):
            frames.append(system.step_count)
            self.frame_count += 1

    stats = simulate(a, pd.Verlet(), 1e-3, 11, every=4, recorder=Frames())
    for _ in range(11):
        b.run(pd.Verlet(), 1e-3, 1)
    assert frames == [4, 8, 11] and stats.steps == 11 and stats.frames == 3
    # Verlet over 11 steps in one call differs from 11 calls only by float64 rounding
    np.testing.assert_allclose(a.positions(), b.positions(), rtol=1e-10, atol=1e-12)
    fresh = sc.builder(5, 0).build(device="cpu", precision="float64")
    assert stats.energy_start == pytest.approx(fresh.kinetic_energy() + fresh.potential_energy(), rel=1e-12)
    assert stats.energy_end == pytest.approx(b.kinetic_energy() + b.potential_energy(), rel=1e-9)


def test_examples_run_renders_after_every_step():
    events = []

    class Example:
        def step(self):
            events.append("step")

        def render(self):
            events.append("render")

        def close(self):
            events.append("close")

    args = argparse.Namespace(num_frames=3, device="cpu", verbose=False)
    pd.examples.run(Example, args)
    assert events == ["step", "render"] * 3 + ["close"]
