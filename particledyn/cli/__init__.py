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
- ``run`` shows the scene and the choice (solver, dt, steps) on stderr before step 1, and an
  estimate of the wall time once the first steps after compiling are timed.

The package: :mod:`.arguments` (the parser), :mod:`.signals`, :mod:`.paths` (output checks),
:mod:`.inputs` (scene, size, device, solver, steps), :mod:`.recording`, :mod:`.summary`,
:mod:`.run` (``particledyn run``) and :mod:`.commands` (``scenes``, ``bench``, ``interact``);
this module holds :func:`main`. The frame loop is the library's (:mod:`particledyn.loop`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

from ..errors import InstabilityError, SceneError
from . import commands
from .arguments import PROG, make_parser
from .commands import cmd_bench, cmd_interact, cmd_scenes
from .inputs import quiet_rerun, resolve_scene
from .paths import check_output_path
from .run import cmd_run
from .signals import SIGNAL_NAMES, Interrupted, SignalGuard
from .summary import energy_sources

__all__ = ["main", "resolve_scene", "check_output_path", "energy_sources", "Interrupted"]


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
            with SignalGuard() as signals:
                code = _main(argv, signals)
        finally:
            if saved_rust_log is None:
                os.environ.pop("RUST_LOG", None)
            else:
                os.environ["RUST_LOG"] = saved_rust_log
    except KeyboardInterrupt:  # Ctrl-C before the guard's handlers were in place, or as they came off
        stop = Interrupted(signal.SIGINT)
        _say(stop)
        code = 128 + stop.signum
    if argv is None and commands.served:  # the program itself (not a call from Python): leave promptly
        _leave(code)
    if argv is None:  # the program: a signal while Python shuts down (Rerun's flush at exit) ends it quietly
        _leave_on_signal(code)
    return code


def _leave_on_signal(code: int) -> None:
    """From now on SIGINT, SIGTERM and SIGHUP end the process at once, without a traceback: with
    status ``code`` if a signal already ended the command, else 128 + the signal. Only once the
    command is over (any recording closed, its footer written): what runs then is the interpreter's
    exit, Rerun's shutdown among it, where a KeyboardInterrupt would print "Exception ignored in
    atexit callback" and a traceback and be lost."""

    def leave(signum, frame) -> None:
        _leave(code if code > 128 else 128 + signum)

    for name in SIGNAL_NAMES:
        signum = getattr(signal, name, None)
        if signum is not None and signal.getsignal(signum) is not signal.SIG_IGN:  # nohup, `cmd &`
            signal.signal(signum, leave)


def _leave(code: int) -> None:
    """Ends the process at once with ``code``, output flushed: ``interact`` has nothing left to
    close, and unloading Warp's native libraries at interpreter exit takes seconds."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _main(argv, signals: SignalGuard) -> int:
    verbose = False
    try:
        try:
            args = make_parser().parse_args(argv)
            verbose = bool(getattr(args, "verbose", False))
            quiet_rerun(verbose)
            if args.command == "scenes":
                code = cmd_scenes(args)
            elif args.command == "bench":
                code = cmd_bench(args)
            elif args.command == "interact":
                code = cmd_interact(args, signals)
            elif args.command == "sweep":
                from ..sweep import run_sweep

                code = run_sweep(args)
            else:
                code = cmd_run(args, signals)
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

