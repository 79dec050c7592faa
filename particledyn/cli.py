"""The ``particledyn`` command line: list scenes, run one into a Rerun recording.

    particledyn scenes
    particledyn run hanging-cloth --out cloth.rrd
    particledyn run examples/scenes/rope_wind.toml --solver rk4 --duration 5 --out rope.rrd
    particledyn interact --port 8765

What it promises (docs/robustness.md has the table of cases and their tests):

- Bad input (SceneError), a blow-up (InstabilityError), a bad option value, an output that cannot
  be written and an unexpected failure are each one line on stderr (exit status 2; 1 for an
  internal error), never a traceback (``--verbose`` shows the traceback of an internal error).
- Every option and output path is checked before any work: ``--out`` never replaces an existing
  file without ``--force``, never the scene file being run, and must name a file in a writable
  folder.
- SIGINT (Ctrl-C), SIGTERM and SIGHUP end a command at any moment with one line and exit status
  128 + the signal number; a recording is closed first, so it verifies.
- A recording that cannot be written (a full disk) stops the run at once, naming the file and
  the cause.
- Warp's and Rerun's own log lines stay off the terminal unless ``--verbose``.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import inspect
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import InstabilityError, SceneError
from .quiet import init_warp, silenced_stderr

__all__ = ["main", "simulate", "RunStats", "resolve_scene", "check_output_path", "energy_sources", "Interrupted"]

PROG = "particledyn"

#: Most steps one run may take: simulated time (a float64 sum of steps) stops advancing near 2**53 steps.
MAX_STEPS = 2**52


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _positive_float(text: str) -> float:
    value = _number(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _nonnegative_float(text: str) -> float:
    value = _number(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _positive_int(text: str) -> int:
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _seed(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _port(text: str) -> int:
    value = _integer(text)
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
                     "rk45, dop853 (default: the scene's)")
    run.add_argument("--dt", type=_positive_float, help="time step [s] (default: the scene's, reduced when "
                     "the size needs it for stability)")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--steps", type=_positive_int, help="number of steps")
    length.add_argument("--duration", type=_positive_float, help="simulated time [s] (default: the scene's)")
    run.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    run.add_argument("--precision", default="float32", help="float32 (default) or float64")
    run.add_argument("--out", metavar="FILE.rrd", help="write a Rerun recording (never replaces an existing "
                     "file without --force, never the scene file)")
    run.add_argument("--force", action="store_true", help="let --out replace an existing file")
    run.add_argument("--every", type=_positive_int, help="steps between recorded frames (default: about 60 "
                     "frames per simulated second)")
    run.add_argument("--seed", type=_seed, help="random seed (default: the scene's, 0)")
    run.add_argument("--size", type=_positive_int, help="scene size, e.g. particles per cloth side "
                     "(built-in scenes; see 'particledyn scenes')")
    run.add_argument("--rtol", type=_nonnegative_float, help="relative tolerance of an adaptive solver (rk45, dop853)")
    run.add_argument("--atol", type=_nonnegative_float, help="absolute tolerance [m, m/s] of an adaptive solver")
    run.add_argument("--no-stability-check", action="store_true", help="run even past the solver's estimated "
                     "stability limit (an experiment: the watchdog still stops a blow-up)")
    run.add_argument("--spawn", action="store_true", help="also stream to a newly spawned Rerun viewer")
    run.add_argument("--connect", metavar="URL", help="also stream to a running Rerun viewer "
                     "(e.g. rerun+http://127.0.0.1:9876/proxy)")
    run.add_argument("--quiet", "-q", action="store_true", help="no progress bar and no summary")
    run.add_argument("--verbose", action="store_true", help="show Warp's and Rerun's messages (initialization, "
                     "compiles, logging) and the traceback of an internal error")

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
                           description="Benchmark tables (and CSV files with --out); see particledyn/bench.")
    _bench_parser(bench)
    if not any("--force" in a.option_strings for a in bench._actions):
        bench.add_argument("--force", action="store_true", help="let --out replace existing result files")
    bench.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, compiles)")
    return parser


# --- signals ---------------------------------------------------------------------------------


_SIGNAL_NAMES = ("SIGINT", "SIGTERM", "SIGHUP")


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP, raised in the main thread: a command ends as it does on Ctrl-C.

    A KeyboardInterrupt (a BaseException), so that no library's ``except Exception`` swallows it.

    Attributes:
        signum: The signal's number; the command exits with status 128 + signum.
        context: Where the command was (e.g. ``at step 40; run.rrd holds the 3 frames so far``).
    """

    def __init__(self, signum: int, context: str = ""):
        super().__init__(signum)
        self.signum = int(signum)
        self.context = context

    def __str__(self) -> str:
        what = "interrupted (Ctrl-C)" if self.signum == signal.SIGINT else f"stopped by {_signal_name(self.signum)}"
        return f"{what}{' ' + self.context if self.context else ''}"


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class _SignalGuard:
    """Turns SIGINT, SIGTERM and SIGHUP into :class:`Interrupted` in the main thread while entered.

    A signal that the process was started ignoring stays ignored (``nohup`` ignores SIGHUP, a
    shell's background job SIGINT).

    Inside :meth:`deferred` (opening and closing a recording) a signal is only remembered, so a
    recording is never left half-written; it is raised when the block ends (``raise_pending``).
    ``received`` keeps the last signal even when a command caught it (``interact`` stops on
    Ctrl-C), so that the exit status still tells.
    """

    def __init__(self):
        self.received: int | None = None
        self.pending: int | None = None
        self._defer = 0
        self._saved = {}

    def __enter__(self) -> "_SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for name in _SIGNAL_NAMES:
                signum = getattr(signal, name, None)
                if signum is not None and signal.getsignal(signum) is not signal.SIG_IGN:  # nohup, `cmd &`
                    self._saved[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)
        self._saved.clear()

    def _handle(self, signum, frame) -> None:
        self.received = signum
        if self._defer:
            self.pending = self.pending or signum
            return
        raise Interrupted(signum)

    def check(self) -> None:
        """Raises a signal that was received but did not end the command: one that landed inside an
        import, which a C extension turned into an ImportError and a library's optional import then
        swallowed (numpy does the first, several packages the second)."""
        if self.received is not None and not self._defer:
            raise Interrupted(self.received)

    def hold(self) -> None:
        """From now on signals are only remembered (the command is over and reporting)."""
        self._defer += 1

    @contextlib.contextmanager
    def deferred(self, *, raise_pending: bool = True):
        """Holds signals back for the block; raises the first one afterwards if ``raise_pending``."""
        self._defer += 1
        try:
            yield
        finally:
            self._defer -= 1
        if raise_pending and not self._defer and self.pending is not None:
            signum, self.pending = self.pending, None
            raise Interrupted(signum)


# --- output paths ----------------------------------------------------------------------------


def check_output_path(path, *, force: bool = False, inputs=(), option: str = "--out") -> Path:
    """Checks an output file before any work; returns it as a Path or raises SceneError.

    Refused: an empty name, a folder, a file in a folder that does not exist or cannot be
    written, an existing file unless ``force`` (a device or pipe such as ``/dev/null`` is written
    to, not replaced), and any of ``inputs`` (the scene file being run), even with ``force``
    (compared as files, so another spelling, a symbolic link or a hard link is caught).
    """
    text = "" if path is None else str(path)
    if not text.strip():
        raise SceneError(f"{option} is empty: give a file name such as run.rrd")
    p = Path(text).expanduser()
    if p.exists():
        for source in inputs:
            try:
                same = os.path.samefile(p, source)
            except OSError:
                same = False
            if same:
                raise SceneError(f"{option} {text} is the scene file being run: it is never replaced, "
                                 f"not even with --force")
        if p.is_dir():
            raise SceneError(f"{option} {text} is a folder: give a file name (e.g. {p / 'run.rrd'})")
        if p.is_file():
            if not force:
                raise SceneError(f"{option} {text} already exists: add --force to replace it")
            if not os.access(p, os.W_OK):
                raise SceneError(f"{option} {text} is not writable")
        return p
    if p.is_symlink():
        raise SceneError(f"{option} {text} is a symbolic link to a file that does not exist: give another name")
    folder = Path(os.path.abspath(p)).parent
    if not folder.exists():
        raise SceneError(f"{option} {text}: folder {folder} does not exist")
    if not folder.is_dir():
        raise SceneError(f"{option} {text}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SceneError(f"{option} {text}: folder {folder} is not writable")
    return p


def _check_output_folder(path, files, *, force: bool, option: str = "--out") -> None:
    """Checks an output folder (created if missing) and the ``files`` to be written in it."""
    text = str(path)
    if not text.strip():
        raise SceneError(f"{option} is empty: give a folder name")
    p = Path(text).expanduser()
    if p.exists():
        if not p.is_dir():
            raise SceneError(f"{option} {text} is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise SceneError(f"{option} {text}: folder {text} is not writable")
        for name in files:
            check_output_path(p / name, force=force, option=option)
        return
    ancestor = Path(os.path.abspath(p)).parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise SceneError(f"{option} {text}: cannot create it inside {ancestor} (not a writable folder)")


# --- scenes ----------------------------------------------------------------------------------


def _is_scene_file(spec: str) -> bool:
    return spec.lower().endswith(".toml") or os.path.sep in spec or Path(spec).is_file()


def resolve_scene(spec: str):
    """A built-in scene by name (case and ``_``/``-`` do not matter), or a scene file (``*.toml`` or an
    existing file). An unknown name is refused with the closest names (``did you mean ...``)."""
    from .scenes import available_scenes, get_scene

    spec = str(spec)
    if _is_scene_file(spec):
        from .scenefile import load_scene

        return load_scene(spec)
    scenes = available_scenes()
    key = spec.strip().lower().replace("_", "-")
    for name in scenes:
        if name.lower() == key:
            return get_scene(name)
    near = difflib.get_close_matches(key, list(scenes), n=2, cutoff=0.6)
    hint = f"did you mean {' or '.join(repr(n) for n in near)}? " if near else ""
    raise SceneError(f"unknown scene {spec!r} ({hint}built-in scenes: {', '.join(scenes)}; "
                     f"or give a .toml scene file)")


def _smallest_size(scene, seed: int) -> int:
    """The smallest ``--size`` the scene builds as asked (smaller ones are clamped up by the scene)."""
    minimum = getattr(scene, "min_size", None)
    if minimum is not None:
        return int(minimum)
    # The scene does not say: clamping shows as the same particle count at two sizes in a row.
    count = [scene.builder(s, seed).particle_count for s in range(1, 3)]
    size = 1
    while size < 32 and count[-2] == count[-1]:
        size += 1
        count.append(scene.builder(size + 1, seed).particle_count)
    return size


def _check_size(scene, size: int | None, seed: int) -> None:
    if size is None:
        return
    if not scene.sized:
        raise SceneError(f"--size applies to built-in scenes; {scene.source} is a scene file")
    if size < 32:
        smallest = _smallest_size(scene, seed)
        if size < smallest:
            what = f" {scene.size_help}" if scene.size_help else ""
            raise SceneError(f"--size {size} is too small for {scene.name}: the smallest is --size {smallest}{what}")


def _build(scene, size, seed, device, precision):
    """The scene's system; a size too large for memory or for NumPy is one SceneError."""
    where = f"{scene.name}" + (f" at --size {size}" if size is not None else "")
    try:
        builder = scene.builder(size, seed)
        return builder.build(device=device, precision=precision)
    except SceneError as e:
        if size is None:
            raise
        raise SceneError(f"{where}: {e}") from None
    except MemoryError as e:
        detail = f": {e}" if str(e) else ""
        raise SceneError(f"{where} does not fit in memory{detail} (try a smaller --size)") from None
    except (OverflowError, ValueError) as e:  # NumPy: "Maximum allowed size exceeded", "array is too big"
        if size is None:
            raise
        raise SceneError(f"{where} is too large to build ({e}); try a smaller --size") from None


# --- devices, solvers, steps ---------------------------------------------------------------


def _check_device(name: str, verbose: bool) -> None:
    """Refuses a device that is not there in one line, before Warp looks it up (and prints its own errors)."""
    import warp as wp

    text = str(name).strip()
    kind, _, index = text.partition(":")
    if kind == "cuda":
        if not wp.is_cuda_available():
            raise SceneError(f"--device {text}: no CUDA device is available on this machine (use --device cpu)")
        count = wp.get_cuda_device_count()
        if index and (not index.isdigit() or int(index) >= count):
            raise SceneError(f"--device {text}: no such CUDA device (this machine has cuda:0 .. cuda:{count - 1})")
    elif text != "cpu":
        raise SceneError(f"--device {text!r} is not a device: use cpu, cuda or cuda:N")
    from .precision import resolve_device

    if verbose:
        resolve_device(text)
    else:
        with silenced_stderr():
            resolve_device(text)


def _tolerant_solvers() -> list[str]:
    """CLI names of the solvers that take ``rtol`` and ``atol`` (the adaptive ones)."""
    from .solvers import SOLVERS

    return [name for name, cls in SOLVERS.items() if "rtol" in inspect.signature(cls).parameters]


def _make_solver(name: str, rtol: float | None, atol: float | None, scene=None):
    """The solver by CLI name with the tolerances given (``--rtol``/``--atol``); a scene's own
    ``solver_options`` (a scene file's rtol, atol) when it runs the scene's own solver."""
    from .solvers import SOLVERS, make_solver

    key = str(name).strip().lower().replace("_", "-")
    if key not in SOLVERS:
        near = difflib.get_close_matches(key, list(SOLVERS), n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise SceneError(f"unknown solver {name!r} ({hint}choose from: {', '.join(SOLVERS)})")
    given = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
    takes = inspect.signature(SOLVERS[key]).parameters
    for option in given:
        if option not in takes:
            raise SceneError(f"--{option} applies to the adaptive solvers ({', '.join(_tolerant_solvers())}); "
                             f"{key} takes fixed steps and has no tolerance")
    own = scene is not None and key == scene.solver
    options = dict(scene.solver_options) if own else {}
    options.update(given)
    return make_solver(key, **options)


def _check_dt(dt: float, precision) -> None:
    """Refuses a step that the precision cannot hold (below its smallest normal number or above its range)."""
    import numpy as np

    info = np.finfo(precision.np_dtype)
    if dt < float(info.tiny):
        raise SceneError(f"--dt {dt:.3g} s is below the smallest normal {precision.name} number "
                         f"({float(info.tiny):.3g}): the step would be lost to rounding")
    if dt > float(info.max):
        raise SceneError(f"--dt {dt:.3g} s is beyond the {precision.name} range ({float(info.max):.3g})")


def _step_count(args, scene, dt: float) -> int:
    """Steps to take: ``--steps``, else ``--duration`` (or the scene's) over dt; at most MAX_STEPS."""
    if args.steps is not None:
        steps, asked = args.steps, f"--steps {args.steps}"
    elif args.duration is None and scene.steps is not None:
        steps, asked = int(scene.steps), f"the scene's {scene.steps} steps"
    else:
        duration = args.duration if args.duration is not None else scene.duration
        ratio = duration / dt
        asked = f"{duration:g} s at dt = {dt:g} s"
        if not math.isfinite(ratio) or ratio > MAX_STEPS:
            raise SceneError(f"{asked} would take {ratio:.3g} steps; at most 2^52 = {MAX_STEPS:.3g} "
                             f"(simulated time stops advancing beyond that)")
        steps = max(1, round(ratio))
    if steps > MAX_STEPS:
        raise SceneError(f"{asked}: at most 2^52 = {MAX_STEPS:.3g} steps (simulated time stops advancing "
                         f"beyond that)")
    return steps


def _preflight(system, solver, dt: float, *, check: bool) -> None:
    """The system's stability check before anything is recorded (``--no-stability-check`` opts out)."""
    system.check_stability = check
    if not check:
        return
    try:
        system.preflight(solver, dt)
    except InstabilityError as e:
        api = "(or set system.check_stability = False to run anyway)"
        text = str(e).replace(api, "") if api in str(e) else str(e)
        raise InstabilityError(f"{text.rstrip()} (or --no-stability-check to run anyway)", step=e.step, time=e.time,
                               particle=e.particle) from None


def _check_spawn() -> None:
    """``--spawn`` fails at once without a display or without the viewer program (not after minutes)."""
    import shutil

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SceneError("--spawn needs a display (DISPLAY and WAYLAND_DISPLAY are not set): record with "
                         "--out FILE.rrd and open it with 'rerun FILE.rrd' where there is one, or --connect URL")
    if shutil.which("rerun") is None:
        raise SceneError("--spawn: the Rerun viewer 'rerun' is not on PATH (it comes with rerun-sdk: "
                         "activate the environment that has it)")


def _quiet_rerun(verbose: bool) -> None:
    """Keeps Rerun's own log lines (Rust, with colour codes) off the terminal unless ``verbose``
    (which shows its warnings and errors, or what RUST_LOG asks for).

    Rerun reads RUST_LOG when it is first imported; so does a viewer that ``--spawn`` starts.
    """
    if verbose:
        os.environ.setdefault("RUST_LOG", "warn")
    else:
        os.environ["RUST_LOG"] = "off"


# --- writing the recording -----------------------------------------------------------------


class _Recording:
    """The command line's side of a :class:`~particledyn.recorder.Recorder`.

    Each frame is logged with signals held back, so a recording always ends on a whole frame; the
    recorder's errors (:class:`~particledyn.recorder.RecordingError`: a write that failed, with
    its cause, raised by the next frame, ``check`` or ``close``) become one SceneError naming the
    file. ``frame_count`` and ``log_seconds`` are the recorder's, so :func:`simulate` takes this in
    place of the recorder.
    """

    def __init__(self, recorder, path: str | None, signals: _SignalGuard, *, file_only: bool):
        self.recorder, self.path, self.signals = recorder, path, signals
        self.file_only = file_only
        self.failed = False

    @classmethod
    def open(cls, args, scene, system, signals: _SignalGuard) -> "_Recording | None":
        """The recording that ``--out`` / ``--spawn`` / ``--connect`` ask for, opened (frame 0), or None."""
        if not (args.out or args.spawn or args.connect):
            return None
        from .recorder import Recorder

        file_only = bool(args.out) and not (args.spawn or args.connect)
        try:
            recorder = Recorder(args.out, body=scene.body, spawn=args.spawn, connect=args.connect)
        except (RuntimeError, OSError, ConnectionError) as e:
            raise SceneError(cls._describe(e, args.out if file_only else None, "cannot start the recording")) from None
        recording = cls(recorder, args.out, signals, file_only=file_only)
        try:
            with recording._failures("cannot start the recording"):
                recorder.open(system)
        except BaseException:
            with contextlib.suppress(Exception):
                recorder.close()
            raise
        return recording

    @property
    def frame_count(self) -> int:
        return self.recorder.frame_count

    @property
    def log_seconds(self) -> float:
        return self.recorder.log_seconds

    def log_frame(self, system) -> None:
        with self._failures(), self.signals.deferred():
            self.recorder.log_frame(system)

    def log_error(self, message: str) -> None:
        with contextlib.suppress(Exception):
            self.recorder.log_error(message)

    def close(self, *, failing: bool) -> None:
        """Closes the recording (the file's footer written); raises SceneError if it could not be
        written, unless ``failing`` (another error is being reported)."""
        with self.signals.deferred(raise_pending=False):
            try:
                with self._failures():
                    self.recorder.close()
            except SceneError:
                if not failing:
                    raise

    @contextlib.contextmanager
    def _failures(self, what: str = "the recording failed"):
        """Turns the recorder's errors into one SceneError (naming the file when only a file is written)."""
        try:
            yield
        except (RuntimeError, OSError) as e:
            self.failed = True
            raise SceneError(self._describe(e, self.path if self.file_only else None, what)) from None

    @staticmethod
    def _describe(error: BaseException, path: str | None, what: str) -> str:
        text = str(error)
        if path is None:
            return f"{what}: {text}"
        return text if path in text else f"cannot write {path}: {text}"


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


def simulate(system, solver, dt: float, steps: int, *, every: int = 1, recorder=None, progress=None,
             stats: RunStats | None = None, check=None) -> RunStats:
    """Takes ``steps`` steps of ``dt`` [s] through ``system.run``; logs a frame to ``recorder`` every ``every`` steps.

    Frame 0 is the initial state (logged by ``recorder.open``) and frame k the state after
    ``k * every`` steps (plus a last frame at the end when ``steps`` is not a multiple). The first
    step runs (and is timed) alone: it includes compiling or loading the kernels. Without a
    recorder, each ``system.run`` call takes a whole number of ``every`` steps, doubled while a call
    takes under 50 ms (so Ctrl-C and the progress bar stay responsive). ``progress`` is a
    tqdm-like object updated with the steps taken. ``stats`` is filled in as the run goes, so it
    is meaningful even when an exception propagates. ``check`` (if given) is called between
    ``system.run`` calls (the command line's: a signal that start-up swallowed ends the run).
    """
    import warp as wp

    stats = RunStats() if stats is None else stats
    stats.particle_count = system.particle_count
    stats.kinetic_start, stats.potential_start = system.kinetic_energy(), system.potential_energy()
    stats.energy_start = stats.kinetic_start + stats.potential_start
    log0 = recorder.log_seconds if recorder is not None else 0.0
    start_step = system.step_count
    every = max(1, int(every))
    frames_per_call = 1
    t0 = time.perf_counter()
    try:
        done = 0
        while done < steps:
            if check is not None:
                check()
            call = time.perf_counter()
            if done == 0:
                system.run(solver, dt, 1)
                wp.synchronize_device(system.device)
                stats.first_step_seconds = time.perf_counter() - t0
                done = 1
            else:
                target = min(steps, (done // every + frames_per_call) * every)
                system.run(solver, dt, target - done)
                done = target
                if recorder is None and time.perf_counter() - call < 0.05:
                    frames_per_call *= 2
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
    stats.kinetic_end, stats.potential_end = system.kinetic_energy(), system.potential_energy()
    stats.energy_end = stats.kinetic_end + stats.potential_end
    return stats


# --- the summary -----------------------------------------------------------------------------


def energy_sources(system, solver) -> list[str]:
    """What changes the mechanical energy besides the integrator's error, in words.

    Damping (springs, angle springs), drag and wind, forces that do work without a potential
    (fields, vortices), inelastic bounces and friction on planes, and implicit Euler's numerical
    damping. An empty list means the scene conserves energy, so a change is the integrator's drift.
    """
    import numpy as np

    from .colliders import Planes
    from .forces import AngleSprings, Force
    from .solvers import ImplicitEuler

    labels = {"springs": "spring damping", "drag": "drag", "wind": "wind"}
    found: list[str] = []

    def add(label: str) -> None:
        if label not in found:
            found.append(label)

    for force in system.forces:
        damping = force.damping_bound(system)
        if damping is not None and np.any(np.asarray(damping) > 0):
            add(labels.get(force.name, f"{force.name} damping"))
        elif isinstance(force, AngleSprings) and np.any(force.kd > 0):
            add("angle-spring damping")
        elif type(force).potential_energy is Force.potential_energy and force.name not in labels:
            add(f"work by {force.name}")  # a force without a potential (a field, a vortex)
    for collider in getattr(system, "colliders", []):
        if isinstance(collider, Planes):
            if np.any(np.asarray(collider.restitution) < 1.0):
                add("inelastic bounces")
            if np.any(np.asarray(collider.friction) > 0.0):
                add("friction")
    if isinstance(solver, ImplicitEuler):
        add("implicit Euler's numerical damping")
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


def _choose(scene, system, solver, *, keep_solver: bool, dt: float | None):
    """(solver, dt, reason): what the run steps with, and why when it is not the scene's default.

    ``scenes.choose`` decides where the scenes module has it (it may pick implicit Euler for a
    large scene); else the scene's dt, capped at 0.8 of the solver's stable step for a sized
    scene. ``keep_solver``: the solver was asked for (``--solver``, tolerances, a scene file's).
    """
    from . import scenes

    choose = getattr(scenes, "choose", None)
    if choose is not None:
        choice = choose(scene, system, solver if keep_solver else None, dt)
        return choice.solver, float(choice.dt), choice.reason
    if dt is None:
        dt = scenes.default_dt(scene, system, solver) if scene.sized else scene.dt
    return solver, float(dt), None


def _print_summary(scene, system, solver, dt, stats: RunStats, args, recorder, reason: str | None) -> None:
    wall = stats.wall_seconds
    rest = stats.steps - 1
    rate_wall = wall - stats.first_step_seconds
    steps_per_s = rest / rate_wall if rest > 0 and rate_wall > 0 else (stats.steps / wall if wall > 0 else math.nan)
    lines = [
        f"scene            {scene.name} ({system.particle_count:,} particles, {solver.name}, dt = {dt:.3g} s, "
        f"{system.device}, {system.precision.name})",
    ]
    if reason:
        lines.append(f"choice           {reason}")
    lines += [
        f"steps            {stats.steps:,}",
        f"simulated time   {stats.sim_time:.4g} s",
        f"wall time        {wall:.3g} s (first step, with Warp compile/load: {stats.first_step_seconds:.3g} s)",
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


def _progress(total: int, quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, delay=0.5, leave=False,
                dynamic_ncols=True, smoothing=0.1)


# --- commands --------------------------------------------------------------------------------


def _cmd_scenes(args) -> int:
    from .scenes import available_scenes

    scenes = available_scenes()
    width = max(len(name) for name in scenes)
    for name, scene in scenes.items():
        print(f"{name:<{width}}  {scene.description} [--size: {scene.size_help}, default {scene.size}; "
              f"{scene.solver}]")
    return 0


def _cmd_run(args, signals: _SignalGuard) -> int:
    from .precision import resolve_precision
    from .scenes import default_every

    # Everything that can be checked without building the scene, first.
    if args.out is not None:
        inputs = [args.scene] if _is_scene_file(args.scene) and Path(args.scene).exists() else []
        check_output_path(args.out, force=args.force, inputs=inputs)
    if args.spawn:
        _check_spawn()
    precision = resolve_precision(args.precision)
    if args.dt is not None:
        _check_dt(args.dt, precision)
    scene = resolve_scene(args.scene)
    seed = scene.seed if args.seed is None else args.seed
    _check_size(scene, args.size, seed)
    solver = _make_solver(args.solver or scene.solver, args.rtol, args.atol, scene)
    init_warp(args.verbose)
    _check_device(args.device, args.verbose)

    system = _build(scene, args.size, seed, args.device, precision.name)
    keep = args.solver is not None or args.rtol is not None or args.atol is not None or not scene.sized
    solver, dt, reason = _choose(scene, system, solver, keep_solver=keep, dt=args.dt)
    _check_dt(dt, precision)
    steps = _step_count(args, scene, dt)
    every = min(args.every or default_every(scene, dt), steps)
    _preflight(system, solver, dt, check=not args.no_stability_check)

    stats = RunStats()
    recorder = progress = None
    failing = True
    try:
        with signals.deferred():  # a signal while opening would leave a recording that no one closes
            recorder = _Recording.open(args, scene, system, signals)
        progress = _progress(steps, args.quiet)
        simulate(system, solver, dt, steps, every=every, recorder=recorder, progress=progress, stats=stats,
                 check=signals.check)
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
        _print_summary(scene, system, solver, dt, stats, args, recorder, reason)
    return 0


#: Bench options and their smallest sensible values (checked before any work).
_BENCH_MINIMA = {"repeats": 1, "steps": 1, "size": 2, "sizes": 2, "levels": 1, "max_steps": 1, "bisections": 0,
                 "watchdog_every": 0}
_BENCH_POSITIVE = ("stiffness", "duration", "dt0", "stiffnesses")


def _check_bench_args(args) -> None:
    for name, least in _BENCH_MINIMA.items():
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and v < least:
                raise SceneError(f"bench --{name.replace('_', '-')} must be >= {least}, got {v}")
        if isinstance(value, list) and not value:
            raise SceneError(f"bench --{name.replace('_', '-')} is empty")
    for name in _BENCH_POSITIVE:
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SceneError(f"bench --{name.replace('_', '-')} must be finite and > 0, got {v}")
    if getattr(args, "solvers", None) is not None:
        for s in args.solvers:
            _make_solver(s, None, None)
    if getattr(args, "out", None) is not None:
        # (the accuracy bench's per-problem plots, accuracy_<problem>.png, are checked by bench.run, which
        # knows the problems, before any work too)
        files = ["accuracy.csv", "accuracy.json", "accuracy.md"] if args.kind == "accuracy" else [f"{args.kind}.csv"]
        _check_output_folder(args.out, files, force=getattr(args, "force", False))


def _cmd_bench(args) -> int:
    from . import bench

    _check_bench_args(args)
    init_warp(args.verbose)
    _check_device(args.device, args.verbose)
    return bench.run(args)


def _cmd_interact(args) -> int:
    from .webapp import serve

    _make_solver(args.solver, None, None)
    init_warp(args.verbose)
    _check_device(args.device, args.verbose)
    return serve(port=args.port, device=args.device, precision=args.precision, solver=args.solver,
                 duration=args.duration, max_frames=args.max_frames, open_browser=args.open)


def _say(line: str) -> None:
    """One line on stderr (whatever the message held)."""
    print(f"{PROG}: {' '.join(str(line).split())}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    """Entry point of the ``particledyn`` console script; returns the exit status.

    0: done; 2: bad input, a blow-up or an output that cannot be written (one line); 1: an
    internal error (one line; ``--verbose`` adds the traceback); 128 + N: ended by signal N
    (130 for Ctrl-C), after closing any recording.
    """
    try:
        saved_rust_log = os.environ.get("RUST_LOG")
        try:
            with _SignalGuard() as signals:
                return _main(argv, signals)
        finally:
            if saved_rust_log is None:
                os.environ.pop("RUST_LOG", None)
            else:
                os.environ["RUST_LOG"] = saved_rust_log
    except KeyboardInterrupt:  # Ctrl-C before the guard's handlers were in place, or as they came off
        stop = Interrupted(signal.SIGINT)
        _say(stop)
        return 128 + stop.signum


def _main(argv, signals: _SignalGuard) -> int:
    verbose = False
    try:
        try:
            args = _make_parser().parse_args(argv)
            verbose = bool(getattr(args, "verbose", False))
            _quiet_rerun(verbose)
            if args.command == "scenes":
                code = _cmd_scenes(args)
            elif args.command == "bench":
                code = _cmd_bench(args)
            elif args.command == "interact":
                code = _cmd_interact(args)
            else:
                code = _cmd_run(args, signals)
        finally:
            signals.hold()  # reporting: a further signal is remembered, never a second exception
    except KeyboardInterrupt as e:  # Interrupted, or Ctrl-C where no handler could be installed
        stop = e if isinstance(e, Interrupted) else Interrupted(signal.SIGINT)
        _say(stop)
        return 128 + stop.signum
    except (SceneError, InstabilityError) as e:
        _say(f"error: {e}")
        return 2
    except MemoryError as e:
        _say(f"error: out of memory{': ' + str(e) if str(e) else ''}: the scene is too large for this "
             f"machine (try a smaller --size)")
        return 2
    except BrokenPipeError:  # e.g. `particledyn run ... | head -1`
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # no second error while Python flushes at exit
        return 0
    except Exception as e:  # a bug: still one line, the traceback on request
        if verbose:
            import traceback

            traceback.print_exc()
        if signals.received is not None:  # a signal that landed inside a C extension's import (numpy turns
            stop = Interrupted(signals.received)  # the KeyboardInterrupt into an ImportError): interrupted
            _say(stop)
            return 128 + stop.signum
        _say(f"internal error: {type(e).__name__}: {e} (a bug; --verbose shows the traceback)")
        return 1
    if signals.received is not None:  # a command that stops on Ctrl-C (interact) caught it
        _say(Interrupted(signals.received))
        return 128 + signals.received
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
