"""``particledyn run``: everything checked before any work, the choice of solver and step shown
before step 1, the library's frame loop (:func:`particledyn.loop.simulate`), one line for any
failure, and the summary."""

from __future__ import annotations

import math
import time
from pathlib import Path

from ..errors import InstabilityError, SceneError
from ..loop import RunStats, simulate
from ..quiet import init_warp
from .inputs import (build, check_device, check_dt, check_seed, check_size, check_spawn, is_scene_file, make_solver,
                     preflight, resolve_scene, scene_dt_name, step_count)
from .paths import check_output_path
from .recording import Recording
from .signals import Interrupted, SignalGuard
from .summary import Announcer, print_summary, progress_bar

__all__ = ["cmd_run", "choose_run"]


def choose_run(scene, system, solver, *, keep_solver: bool, dt: float | None, steps: int | None = None,
               duration: float | None = None):
    """(solver, dt, reason, predicted CG iterations a step or None): what the run steps with, and why
    when it is not the scene's default.

    ``scenes.choose`` decides where the scenes module has it (it may pick implicit Euler for a
    large scene), for the run's ``steps`` (``--steps``, or the scene's own count) or ``duration``
    (``--duration``; None: the scene's); else the scene's dt, capped at 0.8 of the solver's stable
    step for a sized scene. ``keep_solver``: the solver was asked for (``--solver``, tolerances,
    ``--preconditioner``, a scene file's).
    """
    from .. import scenes

    choose = getattr(scenes, "choose", None)
    if choose is not None:
        length = {k: v for k, v in (("steps", steps), ("duration", duration)) if v is not None}
        choice = choose(scene, system, solver if keep_solver else None, dt, **length)
        return choice.solver, float(choice.dt), choice.reason, getattr(choice, "iterations", None)
    if dt is None:
        dt = scenes.default_dt(scene, system, solver) if scene.sized else scene.dt
    return solver, float(dt), None, None


def cmd_run(args, signals: SignalGuard) -> int:
    from ..precision import resolve_precision
    from ..scenes import default_every

    # Everything that can be checked without building the scene, first.
    if args.force and args.out is None:  # (an option that changes nothing is refused, never dropped in silence)
        raise SceneError("--force lets --out replace an existing file: give it with --out FILE.rrd")
    if args.every is not None and args.out is None and not args.spawn and args.connect is None:
        raise SceneError(f"--every {args.every} sets the steps between recorded frames, and nothing is recorded: "
                         "give it with --out FILE.rrd, --spawn or --connect URL")
    if args.out is not None:
        inputs = [args.scene] if is_scene_file(args.scene) and Path(args.scene).exists() else []
        check_output_path(args.out, force=args.force, inputs=inputs, suffix=".rrd")
    if args.connect is not None and not args.connect.strip():  # (an empty URL would record nothing, silently)
        raise SceneError("--connect is empty: give a URL such as rerun+http://127.0.0.1:9876/proxy")
    if args.spawn:
        check_spawn()
    precision = resolve_precision(args.precision)
    if args.dt is not None:
        check_dt(args.dt, precision)
    scene = resolve_scene(args.scene)
    seed = scene.seed if args.seed is None else args.seed
    check_size(scene, args.size, seed)
    if args.seed is not None:  # (a scene without randomness ignored it, in silence)
        check_seed(scene, seed)
    solver = make_solver(args.solver or scene.solver, args.rtol, args.atol, scene, args.preconditioner)
    init_warp(args.verbose)
    check_device(args.device, args.verbose)

    step_count(args, scene, args.dt or scene.dt, final=False)  # a count or duration beyond any run, before the chooser
    started = time.perf_counter()
    system = build(scene, args.size, seed, args.device, precision.name)
    build_seconds = time.perf_counter() - started
    keep = (args.solver is not None or args.rtol is not None or args.atol is not None
            or args.preconditioner is not None or not scene.sized)
    fixed = args.steps if args.steps is not None else (scene.steps if args.duration is None else None)
    solver, dt, reason, predicted = choose_run(scene, system, solver, keep_solver=keep, dt=args.dt, steps=fixed,
                                               duration=args.duration)
    check_dt(dt, precision, "--dt" if args.dt is not None else scene_dt_name(scene))
    steps = step_count(args, scene, dt)
    every = min(args.every or default_every(scene, dt), steps)
    preflight(system, solver, dt, check=not args.no_stability_check)

    import warp as wp

    stats = RunStats()
    recorder = progress = None
    failing = True
    try:
        with signals.deferred():  # a signal while opening would leave a recording that no one closes
            recorder = Recording.open(args, scene, system, signals)
        progress = progress_bar(steps, args.quiet)
        announce = Announcer(steps, quiet=args.quiet, progress=progress,
                             sync=lambda: wp.synchronize_device(system.device))
        announce.before(scene, system, solver, dt, reason)
        simulate(system, solver, dt, steps, every=every, recorder=recorder, stats=stats, check=signals.check,
                 on_steps=announce.steps_done)
        failing = False
    except InstabilityError as e:
        if recorder is not None:
            recorder.log_error(str(e))
        limit = system.max_stable_dt(solver)
        hint = (f"; estimated largest stable dt for {solver.name}: {limit:.3g} s "
                f"(omega_max {system.omega_max():.4g} rad/s)" if 0 < limit < math.inf
                and "stable dt" not in str(e) else "")
        saved = f"; {args.out} holds the {recorder.frame_count} frames before it" if args.out and recorder else ""
        raise InstabilityError(f"{e}{hint}{saved}", step=e.step, time=e.time, particle=e.particle) from None
    except SceneError as e:
        if recorder is not None and recorder.failed:  # the file could not be written: say where the run was
            raise SceneError(f"{e}; the run stopped at step {stats.steps or system.step_count:,} "
                             f"(t = {system.time:.4g} s)") from None
        raise
    except Interrupted as e:
        at = stats.steps or system.step_count
        e.context = f"at step {at:,} of {steps:,}" if at else "before the first step"
        if recorder is not None and args.out:
            e.context += f"; {args.out} holds the {recorder.frame_count} frames so far"
        raise
    finally:
        with signals.deferred(raise_pending=False):
            if progress is not None:
                progress.close()
            if recorder is not None:
                recorder.close(failing=failing)
    if not args.quiet:
        print_summary(scene, system, solver, dt, stats, args, recorder, reason, predicted, build_seconds)
    return 0
