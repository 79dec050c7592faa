"""What a run tells its user: the scene and the choice before step 1 and an estimate of the wall
time (stderr, so they show when stdout is redirected), and the summary at the end (stdout)."""

from __future__ import annotations

import math
import sys

from ..loop import RunStats

__all__ = ["energy_sources", "print_summary", "choice_line", "solve_line", "Announcer", "progress_bar"]

#: The estimate of the wall time is printed once the steps after the first (which includes Warp's
#: compile or load) have taken this long [s].
ESTIMATE_AFTER_SECONDS = 0.5


def energy_sources(system, solver) -> list[str]:
    """What changes the mechanical energy besides the integrator's error, in words: what each force,
    collider and the solver say they dissipate or do (``dissipates(system)``), each once.

    An empty list means the scene conserves energy, so a change is the integrator's drift.
    """
    found: list[str] = []
    parts = [*system.forces, *system.colliders]
    said = [part.dissipates(system) for part in (*parts, solver)]
    for words in said:
        for word in words:
            if word not in found:
                found.append(word)
    return found


def _energy_lines(stats: RunStats, sources: list[str]) -> list[str]:
    """The summary's energy lines: "drift" only for a conservative scene; relative figures against a
    scale that cannot be near zero when anything moves (the largest of |E0|, |E1|, K + |P|)."""
    e0, e1 = stats.energy_start, stats.energy_end
    head = f"energy           {e0:.6g} J -> {e1:.6g} J"
    delta = e1 - e0
    if not math.isfinite(delta):
        return [head]
    scale = max(abs(e0), abs(e1), stats.kinetic_start + abs(stats.potential_start),
                stats.kinetic_end + abs(stats.potential_end))
    relative = f", {100 * delta / scale:+.3g}% of {scale:.4g} J" if math.isfinite(scale) and scale > 1e-300 else ""
    if not sources:
        return [f"{head} (drift {delta:+.3g} J{relative})"]
    return [f"{head} (change {delta:+.3g} J{relative})",
            f"                 the change includes {_join(sources)} (not split from the integrator's drift)"]


def _join(words: list[str]) -> str:
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} and {words[-1]}"


def _steps_from(args, scene, steps: int) -> str:
    """Where the step count came from, in words."""
    if getattr(args, "steps", None) is not None:
        return f"{steps:,} steps: --steps"
    if getattr(args, "duration", None) is not None:
        return f"{steps:,} steps: --duration {args.duration:g} s"
    if scene.steps is not None:
        return f"{steps:,} steps: the scene's"
    return f"{steps:,} steps: the scene's {scene.duration:g} s"


def choice_line(scene, system, solver, dt: float, steps: int, args, reason: str | None) -> str:
    """The summary's ``choice`` line: the solver, dt and step count the run took, and why each: the
    chooser's reason where it changed the scene's defaults, else where each came from."""
    if reason:
        return f"{reason}; {_steps_from(args, scene, steps)}"
    named = getattr(args, "solver", None) is not None
    why_solver = "--solver" if named else ("the scene file's" if not scene.sized else "the scene's solver")
    if getattr(args, "dt", None) is not None:
        why_dt = "--dt"
    else:
        limit = system.max_stable_dt(solver)
        stable = (f", below 0.8 of {solver.name}'s estimated stable step {limit:.3g} s"
                  if 0.0 < limit < math.inf and scene.sized else "")
        why_dt = f"the scene's dt{stable}" if scene.sized else "the scene file's dt"
    return f"{solver.name} ({why_solver}), dt = {dt:.3g} s ({why_dt}); {_steps_from(args, scene, steps)}"


def solve_line(system, solver, dt: float, steps: int, predicted: float | None) -> str | None:
    """The summary's ``linear solve`` line for an implicit solver (one with ``total_iterations``): the
    preconditioner it ran and the CG iterations a step measured in the run, on average and at most
    (and the chooser's prediction); None for the other solvers."""
    total = getattr(solver, "total_iterations", None)
    if total is None or steps < 1:
        return None
    asked = getattr(solver, "preconditioner", None)
    try:
        used = "multigrid" if solver.uses_multigrid(system, dt) else "block Jacobi"
    except Exception:  # (the run has ended; the words are all that is lost)
        used = "?"
    how = f" (--preconditioner {asked})" if asked != "auto" else " (auto: multigrid where it pays)"
    mean = total / steps
    last = solver.last_iterations
    most = getattr(solver, "most_iterations", None)
    at_most = f", {most:,} at most" if most is not None else ""
    expect = f"; predicted about {predicted:.0f}" if predicted is not None else ""
    return (f"CG preconditioned by {used}{how}: {mean:.3g} iterations a step on average{at_most} over "
            f"{steps:,} steps ({total:,} in all, {last} in the last step{expect})")


def _setup_words(solver) -> str:
    """"; the multigrid's set-up in it: S s" where the run built a multigrid hierarchy, else ""."""
    setup = getattr(solver, "multigrid_setup_seconds", None)
    return f"; the multigrid's set-up in it: {setup:.3g} s" if setup is not None else ""


def print_summary(scene, system, solver, dt, stats: RunStats, args, recorder, reason: str | None,
                  predicted: float | None = None, build_seconds: float | None = None) -> None:
    wall = stats.wall_seconds
    rest = stats.steps - 1
    rate_wall = wall - stats.first_step_seconds
    steps_per_s = rest / rate_wall if rest > 0 and rate_wall > 0 else (stats.steps / wall if wall > 0 else math.nan)
    lines = [
        f"scene            {scene.name} ({system.particle_count:,} particles, {solver.name}, dt = {dt:.3g} s, "
        f"{system.device}, {system.precision.name})",
    ]
    lines.append(f"choice           {choice_line(scene, system, solver, dt, stats.steps, args, reason)}")
    solve = solve_line(system, solver, dt, stats.steps, predicted)
    if solve:
        lines.append(f"linear solve     {solve}")
    restarts = getattr(solver, "restarts", None)  # (bdf2: its steps that were backward Euler steps)
    if restarts is not None and restarts > 1 and stats.steps > 0:
        why = (": the scene's colliders restart the two-step history every step" if system.colliders
               else " (a restart of the two-step history)")
        lines.append(f"bdf2 history     {min(restarts, stats.steps):,} of {stats.steps:,} steps were backward Euler "
                     f"steps{why}")
    lines += [
        f"steps            {stats.steps:,}",
        f"simulated time   {stats.sim_time:.4g} s",
        *([f"build            {build_seconds:.3g} s (the scene's arrays and topology, before the first step; not in"
           " the wall time)"] if build_seconds is not None else []),
        f"wall time        {wall:.3g} s (first step, with Warp compile/load: {stats.first_step_seconds:.3g} s"
        f"{_setup_words(solver)})",
        f"steps/s          {f'{steps_per_s:,.0f}' if steps_per_s >= 100 else f'{steps_per_s:.3g}'}"
        + (" (after the first step)" if rest > 0 else ""),
        f"particle-steps/s {steps_per_s * system.particle_count:.3g}",
        *_energy_lines(stats, energy_sources(system, solver)),
        f"state            {'finite' if stats.finite else 'NOT finite'}",
    ]
    if recorder is not None:
        where = args.out or "viewer"
        lines.append(f"logging          {stats.log_seconds:.3g} s ({stats.frames} frames -> {where})")
    print("\n".join(lines))


def plural(count: int, word: str) -> str:
    """``1 step``, ``2,000 steps``."""
    return f"{count:,} {word}" + ("" if count == 1 else "s")


class Announcer:
    """The lines a run prints on stderr as it goes: the scene and the choice before step 1, then one
    estimate of the wall time once the steps after the first have taken
    :data:`ESTIMATE_AFTER_SECONDS` (compiling excluded). Written through the progress bar when
    there is one, so that its line stays whole."""

    def __init__(self, steps: int, *, quiet: bool, sync=None, progress=None):
        self.steps, self.quiet, self.sync, self.progress = int(steps), quiet, sync, progress
        self._since = None  # (steps done, time) when the first step had ended
        self.estimated: float | None = None

    def say(self, line: str) -> None:
        if self.quiet:
            return
        text = f"particledyn run: {line}"  # not "particledyn:", which starts the one line of an error
        if self.progress is not None:
            self.progress.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def before(self, scene, system, solver, dt: float, reason: str | None) -> None:
        """The scene line and the choice (solver, dt, steps), before step 1."""
        self.say(f"{scene.name}: {plural(system.particle_count, 'particle')}, {system.device}, "
                 f"{system.precision.name}")
        self.say(f"{solver.name}, dt = {dt:.3g} s, {plural(self.steps, 'step')} ({self.steps * dt:.4g} s simulated)"
                 + (f"; {reason}" if reason else ""))

    def steps_done(self, done: int) -> None:
        """After each call of the frame loop: the progress bar, and the estimate once."""
        import time

        if self.progress is not None:
            self.progress.update(done - self.progress.n)
        if self.estimated is not None or self.quiet or done >= self.steps:
            return
        if self._since is None:  # the first step (with compiling) has just ended
            self._since = (done, time.perf_counter())
            return
        if self.sync is not None:
            self.sync()
        first, start = self._since
        elapsed = time.perf_counter() - start
        if elapsed < ESTIMATE_AFTER_SECONDS or done <= first:
            return
        per_step = elapsed / (done - first)
        self.estimated = per_step * (self.steps - done)
        self.say(f"about {_duration(self.estimated)} of wall time to go ({_duration(per_step)} a step, "
                 f"measured over {plural(done - first, 'step')} after the first)")


def _duration(seconds: float) -> str:
    if seconds >= 90 * 60:
        return f"{seconds / 3600:.3g} h"
    if seconds >= 90:
        return f"{seconds / 60:.3g} min"
    if seconds >= 0.1:
        return f"{seconds:.3g} s"
    return f"{1e3 * seconds:.3g} ms"


def progress_bar(total: int, quiet: bool):
    """A tqdm bar on stderr when it is a terminal (and tqdm is there), else None."""
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, delay=0.5, leave=False,
                dynamic_ncols=True, smoothing=0.1)
