"""The command line's options: the parser, and the option types that refuse a bad value in one line."""

from __future__ import annotations

import argparse

from .types import nonnegative_float, port, positive_float, positive_int, seed

__all__ = ["PROG", "PRECONDITIONERS", "make_parser"]

PROG = "particledyn"

#: ``--preconditioner``'s choices (the implicit solvers' ``PRECONDITIONERS``, here without importing Warp).
PRECONDITIONERS = ("auto", "multigrid", "jacobi")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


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
    run.add_argument("--dt", type=positive_float, help="time step [s] (default: the scene's, reduced when "
                     "the size needs it for stability)")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--steps", type=positive_int, help="number of steps")
    length.add_argument("--duration", type=positive_float, help="simulated time [s] (default: the scene's)")
    run.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    run.add_argument("--precision", default="float32", help="float32 (default) or float64")
    run.add_argument("--out", metavar="FILE.rrd", help="write a Rerun recording (never replaces an existing "
                     "file without --force, never the scene file)")
    run.add_argument("--force", action="store_true", help="let --out replace an existing file (or name a "
                     "file that does not end in .rrd)")
    run.add_argument("--every", type=positive_int, help="steps between recorded frames (default: about 60 "
                     "frames per simulated second)")
    run.add_argument("--seed", type=seed, help="random seed (default: the scene's, 0)")
    run.add_argument("--size", type=positive_int, help="scene size, e.g. particles per cloth side "
                     "(built-in scenes; see 'particledyn scenes')")
    run.add_argument("--rtol", type=nonnegative_float, help="relative tolerance of an adaptive solver (rk45, dop853)")
    run.add_argument("--atol", type=nonnegative_float, help="absolute tolerance [m, m/s] of an adaptive solver")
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
    inter.add_argument("--port", type=port, default=8765, help="TCP port on 127.0.0.1 (default: 8765; "
                       "0 picks a free one)")
    inter.add_argument("--device", default="cpu", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    inter.add_argument("--precision", default="float32", help="float32 (default) or float64")
    inter.add_argument("--solver", default="symplectic-euler", help="solver (default: symplectic-euler)")
    bound = inter.add_mutually_exclusive_group()
    bound.add_argument("--duration", type=positive_float, help="stop after this many wall-clock seconds")
    bound.add_argument("--max-frames", type=positive_int, help="stop after this many simulated frames")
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
