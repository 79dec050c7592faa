"""The command line's options: the parser, and the option types that refuse a bad value in one line."""

from __future__ import annotations

import argparse
import math

__all__ = ["PROG", "PRECONDITIONERS", "make_parser"]

PROG = "particledyn"

#: ``--preconditioner``'s choices (the implicit solvers' ``PRECONDITIONERS``, here without importing Warp).
PRECONDITIONERS = ("auto", "multigrid", "jacobi")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


def _parsed(text: str, kind: type, noun: str):
    """``kind(text)`` (float or int), or the argument error saying that ``text`` is not ``noun``."""
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None


def _number(text: str) -> float:
    return _parsed(text, float, "a number")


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
    return _parsed(text, int, "an integer")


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


def make_parser() -> argparse.ArgumentParser:
    from .. import __version__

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
                     "bdf2, rk45, dop853 (default: the scene's)")
    run.add_argument("--dt", type=_positive_float, help="time step [s] (default: the scene's, reduced when "
                     "the size needs it for stability)")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--steps", type=_positive_int, help="number of steps")
    length.add_argument("--duration", type=_positive_float, help="simulated time [s] (default: the scene's)")
    run.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    run.add_argument("--precision", default="float32", help="float32 (default) or float64")
    run.add_argument("--out", metavar="FILE.rrd", help="write a Rerun recording (never replaces an existing "
                     "file without --force, never the scene file)")
    run.add_argument("--force", action="store_true", help="let --out replace an existing file (or name a "
                     "file that does not end in .rrd)")
    run.add_argument("--every", type=_positive_int, help="steps between recorded frames (default: about 60 "
                     "frames per simulated second)")
    run.add_argument("--seed", type=_seed, help="random seed (default: the scene's, 0)")
    run.add_argument("--size", type=_positive_int, help="scene size, e.g. particles per cloth side "
                     "(built-in scenes; see 'particledyn scenes')")
    run.add_argument("--rtol", type=_nonnegative_float, help="relative tolerance of an adaptive solver (rk45, dop853)")
    run.add_argument("--atol", type=_nonnegative_float, help="absolute tolerance [m, m/s] of an adaptive solver")
    run.add_argument("--preconditioner", choices=PRECONDITIONERS, help="the implicit solvers' (implicit-euler, "
                     "bdf2) CG preconditioner: auto (multigrid where it pays: large stiff scenes, else block "
                     "Jacobi; the default), multigrid or jacobi")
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

    from ..bench import build_parser as _bench_parser

    bench = sub.add_parser("bench", help="benchmarks: throughput, accuracy (work-precision) or stability",
                           description="Benchmark tables (and CSV files with --out); see particledyn/bench.")
    _bench_parser(bench)
    if not any("--force" in a.option_strings for a in bench._actions):
        bench.add_argument("--force", action="store_true", help="let --out replace existing result files")
    bench.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, compiles)")

    from ..sweep import build_parser as _sweep_parser

    _sweep_parser(sub.add_parser("sweep", help="many worlds of one scene with varied parameters: a table per world",
                                 description="Run N worlds of a scene in one batch, varying parameters over them, "
                                 "and write DIR/worlds.csv (and .parquet): one row per world."))
    return parser
