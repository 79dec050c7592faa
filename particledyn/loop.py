"""The frame loop: steps taken in calls to ``system.run``, a frame after every ``every`` steps.

One loop for the command line (``particledyn run``), :meth:`particledyn.Recorder.run` and
``pd.examples.run``:

- :func:`frame_loop` takes the steps through a callable ``advance(n)`` and calls ``frame()``
  after every ``every`` steps and after the last. The first step runs (and is timed) alone: it
  includes compiling or loading the kernels.
- :func:`simulate` is that loop over ``system.run(solver, dt, n)``, logging each frame to a
  recorder and filling a :class:`RunStats` (energies before and after, wall times).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

from . import validate
from .errors import InstabilityError

__all__ = ["frame_loop", "simulate", "RunStats"]

#: Without frames to log, a call to ``advance`` is doubled while it takes less than this [s], so
#: that a signal check and a progress bar still come often.
RESPONSIVE_SECONDS = 0.05


def frame_loop(advance: Callable[[int], None], steps: int, *, every: int = 1, frame: Callable[[], None] | None = None,
               sync: Callable[[], None] | None = None, check: Callable[[], None] | None = None,
               on_steps: Callable[[int], None] | None = None) -> float:
    """Takes ``steps`` steps through ``advance(n)``, calling ``frame()`` after every ``every`` steps.

    Frame k is the state after ``k * every`` steps, plus a last frame at the end when ``steps`` is
    not a multiple of ``every``. The first step runs alone, then ``sync()`` (e.g. waiting for the
    device), and its wall time is returned: it includes compiling or loading the kernels. Without
    ``frame``, each later call takes a whole number of ``every`` steps, doubled while a call takes
    under :data:`RESPONSIVE_SECONDS`.

    Args:
        advance: Takes ``n`` steps (``n >= 1``).
        steps: Steps to take in all.
        every: Steps between frames (>= 1).
        frame: Called after every ``every`` steps and after the last one.
        sync: Called after the first step, before its time is read.
        check: Called before each call to ``advance`` (it may raise to end the loop).
        on_steps: Called with the steps taken so far after each call (a progress bar).

    Returns:
        The wall time of the first step [s] (0 when ``steps`` < 1).
    """
    steps = validate.count(steps, "frame_loop: steps")  # (int() ran 2.5 as 2; every 1.5 as 1 and 0 as 1)
    every = validate.count(every, "frame_loop: every", minimum=1)
    calls_of = 1  # frames per call, without frames to log
    first = 0.0
    done = 0
    while done < steps:
        if check is not None:
            check()
        start = time.perf_counter()
        if done == 0:
            advance(1)
            if sync is not None:
                sync()
            first = time.perf_counter() - start
            done = 1
        else:
            target = min(steps, (done // every + calls_of) * every)
            advance(target - done)
            done = target
            if frame is None and time.perf_counter() - start < RESPONSIVE_SECONDS:
                calls_of *= 2
        if frame is not None and (done % every == 0 or done == steps):
            frame()
        if on_steps is not None:
            on_steps(done)
    return first


@dataclass
class RunStats:
    """What a run did and how long it took.

    Attributes:
        steps: Steps taken. sim_time: Simulated time reached [s].
        wall_seconds: Wall time stepping [s], logging excluded (the first step included).
        first_step_seconds: Wall time of the first step [s] (includes Warp's compile or load).
        log_seconds: Wall time inside the recorder [s].
        frames: Frames recorded.
        energy_start, energy_end: Total mechanical energy [J] before and after.
        kinetic_start, kinetic_end, potential_start, potential_end: Its two parts [J].
        finite: Whether the state stayed finite.
        particle_count: Particles simulated.
    """

    steps: int = 0
    sim_time: float = 0.0
    wall_seconds: float = 0.0
    first_step_seconds: float = 0.0
    log_seconds: float = 0.0
    frames: int = 0
    energy_start: float = math.nan
    energy_end: float = math.nan
    kinetic_start: float = math.nan
    kinetic_end: float = math.nan
    potential_start: float = math.nan
    potential_end: float = math.nan
    finite: bool = True
    particle_count: int = 0


def simulate(system, solver, dt: float, steps: int, *, every: int = 1, recorder=None, stats: RunStats | None = None,
             check: Callable[[], None] | None = None, on_steps: Callable[[int], None] | None = None,
             energies: bool = True) -> RunStats:
    """Takes ``steps`` steps of ``dt`` [s] through ``system.run``; logs a frame to ``recorder`` after
    every ``every`` steps and after the last (:func:`frame_loop`).

    Frame 0 (the initial state) is the recorder's own, logged when it opens. ``stats`` is filled in
    as the run goes, so it is meaningful even when an exception propagates.

    Args:
        system: The system to advance.
        solver: The solver, as ``system.run`` takes it.
        dt: Time step [s].
        steps: Steps to take.
        every: Steps between recorded frames.
        recorder: Anything with ``log(system)``, ``log_seconds`` and ``frame_count`` (a
            :class:`~particledyn.Recorder`), or None.
        stats: The RunStats to fill (a fresh one if None).
        check: Called between calls to ``system.run`` (may raise to end the run).
        on_steps: Called with the steps taken so far after each call.
        energies: Measure the energies before and after (``stats.energy_start``, ``energy_end``).

    Returns:
        The filled RunStats.

    Raises:
        InstabilityError: the run blew up (``stats.finite`` is then False).
    """
    import warp as wp

    stats = RunStats() if stats is None else stats
    stats.particle_count = system.particle_count
    if energies:
        stats.kinetic_start, stats.potential_start = system.kinetic_energy(), system.potential_energy()
        stats.energy_start = stats.kinetic_start + stats.potential_start
    log0 = recorder.log_seconds if recorder is not None else 0.0
    start_step = system.step_count
    t0 = time.perf_counter()
    try:
        stats.first_step_seconds = frame_loop(
            lambda n: system.run(solver, dt, n), steps, every=every,
            frame=None if recorder is None else (lambda: recorder.log(system)),
            sync=lambda: wp.synchronize_device(system.device), check=check, on_steps=on_steps)
        wp.synchronize_device(system.device)
    except InstabilityError:
        stats.finite = False
        raise
    finally:
        elapsed = time.perf_counter() - t0
        stats.steps = system.step_count - start_step
        stats.sim_time = system.time
        stats.log_seconds = (recorder.log_seconds - log0) if recorder is not None else 0.0
        stats.wall_seconds = elapsed - stats.log_seconds
        stats.frames = recorder.frame_count if recorder is not None else 0
    if energies:
        stats.kinetic_end, stats.potential_end = system.kinetic_energy(), system.potential_energy()
        stats.energy_end = stats.kinetic_end + stats.potential_end
    return stats
