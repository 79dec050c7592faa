"""The ``particledyn`` command line: list scenes, run one into a Rerun recording.

    particledyn scenes
    particledyn run hanging-cloth --out cloth.rrd
    particledyn run examples/scenes/rope_wind.toml --solver rk4 --duration 5 --out rope.rrd
    particledyn interact --port 8765

Bad input (SceneError), a blow-up (InstabilityError) and bad option values are reported as one
line on stderr with exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import InstabilityError, SceneError

__all__ = ["main", "simulate", "RunStats", "resolve_scene"]

PROG = "particledyn"


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535, got {text}")
    return value


def _make_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog=PROG, description="Witkin-style particle dynamics on NVIDIA Warp, recorded for Rerun.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    sub.add_parser("scenes", help="list the built-in scenes, one line each")

    run = sub.add_parser("run", help="run a built-in scene or a TOML scene file",
                         description="Run a scene and optionally record it for the Rerun viewer.")
    run.add_argument("scene", metavar="SCENE_OR_TOML", help="a built-in scene name (see 'particledyn scenes') "
                     "or a .toml scene file")
    run.add_argument("--solver", help="solver: euler, midpoint, rk4, symplectic-euler, verlet, implicit-euler, "
                     "rk45 (default: the scene's)")
    run.add_argument("--dt", type=_positive_float, help="time step [s] (default: the scene's, reduced when "
                     "the size needs it for stability)")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--steps", type=_positive_int, help="number of steps")
    length.add_argument("--duration", type=_positive_float, help="simulated time [s] (default: the scene's)")
    run.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    run.add_argument("--precision", default="float32", help="float32 (default) or float64")
    run.add_argument("--out", metavar="FILE.rrd", help="write a Rerun recording")
    run.add_argument("--every", type=_positive_int, help="steps between recorded frames (default: about 60 "
                     "frames per simulated second)")
    run.add_argument("--seed", type=_seed, help="random seed (default: the scene's, 0)")
    run.add_argument("--size", type=_positive_int, help="scene size, e.g. particles per cloth side "
                     "(built-in scenes; see 'particledyn scenes')")
    run.add_argument("--spawn", action="store_true", help="also stream to a newly spawned Rerun viewer")
    run.add_argument("--connect", metavar="URL", help="also stream to a running Rerun viewer "
                     "(e.g. rerun+http://127.0.0.1:9876/proxy)")
    run.add_argument("--quiet", "-q", action="store_true", help="no progress bar and no summary")
    run.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, compiles)")

    inter = sub.add_parser("interact", help="the 2-D interactive simulator in a web browser",
                           description="Serve the 2-D interactive simulator (Create, Attach, Drag, Nail) "
                           "on http://127.0.0.1:PORT/?token=... (a fresh secret token each launch) until Ctrl-C.")
    inter.add_argument("--port", type=_port, default=8765, help="TCP port on 127.0.0.1 (default: 8765; "
                       "0 picks a free one)")
    inter.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    inter.add_argument("--precision", default="float32", help="float32 (default) or float64")
    inter.add_argument("--solver", default="symplectic-euler", help="solver (default: symplectic-euler)")
    bound = inter.add_mutually_exclusive_group()
    bound.add_argument("--duration", type=_positive_float, help="stop after this many wall-clock seconds")
    bound.add_argument("--max-frames", type=_positive_int, help="stop after this many simulated frames")
    inter.add_argument("--open", action="store_true", help="open the page in a web browser")
    inter.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, compiles)")

    from .bench import build_parser as _bench_parser

    bench = sub.add_parser("bench", help="benchmarks: throughput, accuracy (work-precision) or stability",
                           description="Benchmark tables (and CSV files with --out); see particledyn/bench.py.")
    _bench_parser(bench)
    bench.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, compiles)")
    return parser


# --- the simulation loop ---------------------------------------------------------------------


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
    finite: bool = True
    particle_count: int = 0


def simulate(system, solver, dt: float, steps: int, *, every: int = 1, recorder=None, progress=None,
             stats: RunStats | None = None) -> RunStats:
    """Takes ``steps`` steps of ``dt`` [s]; logs a frame to ``recorder`` every ``every`` steps.

    Frame 0 is the initial state (logged by ``recorder.open``) and frame k the state after
    ``k * every`` steps (plus a last frame at the end when ``steps`` is not a multiple).
    ``progress`` is a tqdm-like object updated with the steps taken. ``stats`` is filled in as
    the run goes, so it is meaningful even when an InstabilityError propagates.
    """
    import warp as wp

    stats = RunStats() if stats is None else stats
    stats.particle_count = system.particle_count
    stats.energy_start = system.energy()
    log0 = recorder.log_seconds if recorder is not None else 0.0
    start_step = system.step_count
    t0 = time.perf_counter()
    try:
        done = 0
        while done < steps:
            chunk = min(every - (done % every), steps - done)
            if done == 0:  # time the first step apart: it includes compiling or loading the kernels
                solver.step(system, dt)
                wp.synchronize_device(system.device)
                stats.first_step_seconds = time.perf_counter() - t0
                chunk -= 1
                done += 1
            for _ in range(chunk):
                solver.step(system, dt)
            done += chunk
            if recorder is not None and (done % every == 0 or done == steps):
                recorder.log_frame(system)
            if progress is not None:
                progress.update(done - progress.n)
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
    stats.energy_end = system.energy()
    return stats


# --- scenes ----------------------------------------------------------------------------------


def resolve_scene(spec: str):
    """A built-in scene by name, or a scene file (``*.toml`` or an existing file)."""
    from .scenes import get_scene

    if spec.lower().endswith(".toml") or os.path.sep in spec or Path(spec).is_file():
        from .scenefile import load_scene

        return load_scene(spec)
    return get_scene(spec)


def _cmd_scenes(args) -> int:
    from .scenes import available_scenes

    scenes = available_scenes()
    width = max(len(name) for name in scenes)
    for name, scene in scenes.items():
        print(f"{name:<{width}}  {scene.description} [--size: {scene.size_help}, default {scene.size}; "
              f"{scene.solver}]")
    return 0


def _init_warp(verbose: bool) -> None:
    """Initializes Warp, quietly unless ``verbose`` (its native init may write a CUDA-driver warning
    on machines without a GPU straight to file descriptor 2: that is silenced too)."""
    import warp as wp

    if verbose:
        wp.init()
        return
    wp.config.quiet = True  # Warp < 1.10
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _progress(total: int, quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, delay=0.5, leave=False,
                dynamic_ncols=True, smoothing=0.1)


def _cmd_run(args) -> int:
    from .scenes import default_dt, default_every
    from .solvers import make_solver

    scene = resolve_scene(args.scene)
    if args.size is not None and not scene.sized:
        raise SceneError(f"--size applies to built-in scenes; {scene.source} is a scene file")
    seed = scene.seed if args.seed is None else args.seed
    builder = scene.builder(args.size, seed)
    _init_warp(args.verbose)
    system = builder.build(device=args.device, precision=args.precision)
    own = args.solver is None or args.solver.strip().lower().replace("_", "-") == scene.solver
    solver = make_solver(args.solver or scene.solver, **(scene.solver_options if own else {}))
    dt = args.dt if args.dt is not None else (default_dt(scene, system, solver) if scene.sized else scene.dt)
    if args.steps is not None:
        steps = args.steps
    elif args.duration is not None:
        steps = max(1, round(args.duration / dt))
    elif scene.steps is not None:
        steps = scene.steps
    else:
        steps = max(1, round(scene.duration / dt))
    every = args.every or default_every(scene, dt)

    recorder = None
    if args.out or args.spawn or args.connect:
        from .recorder import Recorder

        if args.out:
            out = Path(args.out)
            if out.parent and not out.parent.exists():
                raise SceneError(f"--out {args.out}: folder {out.parent} does not exist")
        try:
            recorder = Recorder(args.out, body=scene.body, spawn=args.spawn, connect=args.connect)
        except Exception as e:  # the viewer could not be spawned or reached, the file not created
            raise SceneError(f"cannot start the recording: {e}") from None
        recorder.open(system)

    progress = _progress(steps, args.quiet)
    stats = RunStats()
    try:
        simulate(system, solver, dt, steps, every=every, recorder=recorder, progress=progress, stats=stats)
    except InstabilityError as e:
        if progress is not None:
            progress.close()
        if recorder is not None:
            recorder.log_error(str(e))
            try:
                recorder.close()
            except RuntimeError:
                pass  # the file is closed; the blow-up is the error to report
        limit = system.max_stable_dt(solver)
        hint = (f"; estimated largest stable dt for {solver.name}: {limit:.3g} s "
                f"(omega_max {system.omega_max():.4g} rad/s)" if 0 < limit < math.inf else "")
        saved = f"; {args.out} holds the {recorder.frame_count} frames before it" if args.out else ""
        raise InstabilityError(f"{e}{hint}{saved}", step=e.step, time=e.time, particle=e.particle) from None
    except KeyboardInterrupt:
        if progress is not None:
            progress.close()
        if recorder is not None:
            try:
                recorder.close()
            except RuntimeError:
                pass
        print(f"{PROG}: interrupted at step {stats.steps or system.step_count}"
              + (f"; {args.out} holds the frames so far" if args.out else ""), file=sys.stderr)
        return 130
    if progress is not None:
        progress.close()
    if recorder is not None:
        try:
            recorder.close()
        except RuntimeError as e:
            raise SceneError(str(e)) from None
    if not args.quiet:
        _print_summary(scene, system, solver, dt, stats, args, recorder)
    return 0


def _print_summary(scene, system, solver, dt, stats: RunStats, args, recorder) -> None:
    wall = stats.wall_seconds
    rest = stats.steps - 1
    rate_wall = wall - stats.first_step_seconds
    steps_per_s = rest / rate_wall if rest > 0 and rate_wall > 0 else (stats.steps / wall if wall > 0 else math.nan)
    e0, e1 = stats.energy_start, stats.energy_end
    change = (e1 - e0) / abs(e0) if abs(e0) > 1e-300 else math.nan
    lines = [
        f"scene            {scene.name} ({system.particle_count:,} particles, {solver.name}, dt = {dt:.3g} s, "
        f"{system.device}, {system.precision.name})",
        f"steps            {stats.steps:,}",
        f"simulated time   {stats.sim_time:.4g} s",
        f"wall time        {wall:.3g} s (first step, with Warp compile/load: {stats.first_step_seconds:.3g} s)",
        f"steps/s          {steps_per_s:,.0f}" + (" (after the first step)" if rest > 0 else ""),
        f"particle-steps/s {steps_per_s * system.particle_count:.3g}",
        f"energy           {e0:.6g} J -> {e1:.6g} J (drift {change:+.3%})" if math.isfinite(change)
        else f"energy           {e0:.6g} J -> {e1:.6g} J",
        f"state            {'finite' if stats.finite else 'NOT finite'}",
    ]
    if recorder is not None:
        where = args.out or "viewer"
        lines.append(f"logging          {stats.log_seconds:.3g} s ({stats.frames} frames -> {where})")
    print("\n".join(lines))


def main(argv=None) -> int:
    """Entry point of the ``particledyn`` console script; returns the exit status."""
    parser = _make_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "scenes":
            return _cmd_scenes(args)
        if args.command == "bench":
            from . import bench

            _init_warp(args.verbose)
            return bench.run(args)
        if args.command == "interact":
            from .webapp import serve

            _init_warp(args.verbose)
            return serve(port=args.port, device=args.device, precision=args.precision, solver=args.solver,
                         duration=args.duration, max_frames=args.max_frames, open_browser=args.open)
        return _cmd_run(args)
    except (SceneError, InstabilityError) as e:
        message = " ".join(str(e).split())  # one line, whatever the message held
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{PROG}: error: out of memory: the scene is too large for this machine (try a smaller --size)",
              file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `particledyn run ... | head -1`
        try:
            sys.stdout = open(os.devnull, "w")  # no second error while Python flushes at exit
        except OSError:
            pass
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
