"""Benchmarks: throughput, work-precision (error against run time) and stability.

    particledyn bench throughput [--device D] [--sizes 32,128,512] [--solvers rk4,verlet] [--out DIR]
    particledyn bench accuracy   [--device D] [--quick] [--problems cloth] [--no-peer] [--out DIR]
    particledyn bench accuracy   --problems hanging-cloth-256 --duration 1 [--budget S]
    particledyn bench stability  [--device D] [--quick] [--out DIR]

Each prints a table (and writes files under --out: CSV; for accuracy also JSON, Markdown and one
PNG plot per problem). Timings exclude compilation and allocation (warm-up runs first),
synchronize the device, and take the median of --repeats runs; the device name is printed with
every table. Compare numbers only within one run on one device. Every run of the accuracy and
stability benchmarks is capped at --max-run-seconds (a capped run is listed as a timeout) and
progress goes to stderr. The SciPy peers of the accuracy benchmark need SciPy
(``pip install 'particledyn[compare]'``), the plots matplotlib (``particledyn[plot]``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile

import numpy as np
import warp as wp

from ..cli.types import integer
from ..errors import SceneError
from ..precision import resolve_device
from ..solvers import SOLVERS
from .accuracy import earlier_outputs, output_files, print_summary, work_precision, write_outputs
from .common import cloth_scene, device_name, newton_peer
from .problems import DEFAULT_PROBLEMS, PROBLEMS, check_problem_name
from .stability import stability_limits
from .throughput import throughput

__all__ = ["main", "run", "build_parser", "cloth_scene", "newton_peer", "device_name", "throughput",
           "work_precision", "stability_limits"]


def _print_table(rows: list[dict], title: str) -> None:
    if not rows:
        print(f"\n{title}\n(no rows)")
        return
    keys = list(rows[0].keys())
    for r in rows:
        keys += [k for k in r if k not in keys]

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    cells = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    print(f"\n{title}")
    print("  ".join(k.ljust(w) for k, w in zip(keys, widths)))
    for c in cells:
        print("  ".join(v.ljust(w) for v, w in zip(c, widths)))


def _write_csv(rows, path):
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


# --- arguments: parsed by argparse (one line for what is not a number), checked by _validate ---------


def _number(kind):
    what = "an integer" if kind is int else "a number"

    def parse(text):
        if kind is int:
            return integer(text)  # (ASCII digits: int() took "5_0" as 50)
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    parse.__name__ = kind.__name__
    return parse


def _csv_list(item, what):
    def parse(text):
        items = [v.strip() for v in str(text).split(",")]
        if not all(items):  # (an empty item, "4," or "4,,8", is a typo: it used to be skipped)
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}, got {text!r}")
        values = [item(v) for v in items]
        twice = next((v for k, v in enumerate(values) if v in values[:k]), None)
        if twice is not None:  # (a repeated item ran its benchmark twice: duplicate rows)
            raise argparse.ArgumentTypeError(f"{twice!r} is given twice in {text!r}")
        return values
    return parse


#: Options and their smallest values; options that must be finite and > 0 (checked before any work).
_MINIMA = {"repeats": 1, "steps": 1, "size": 2, "sizes": 2, "levels": 1, "max_steps": 1, "bisections": 0,
           "watchdog_every": 0}
_POSITIVE = ("stiffness", "duration", "stiffnesses", "tolerances", "max_run_seconds", "budget")


#: The benchmarks that read each option of only some of them, and the option's default: another benchmark given
#: it would ignore it in silence (``bench stability --sizes 1024`` ran its own size), so it is refused.
_READ_BY = {"sizes": (("throughput",), None), "steps": (("throughput",), 20), "watchdog_every": (("throughput",), 50),
            "repeats": (("throughput", "accuracy"), None), "problems": (("accuracy",), None),
            "size": (("accuracy", "stability"), None), "stiffness": (("accuracy",), None),
            "duration": (("accuracy", "stability"), None), "levels": (("accuracy",), None),
            "tolerances": (("accuracy",), None), "budget": (("accuracy",), None), "no_peer": (("accuracy",), False),
            "clock": (("accuracy",), "wall"), "max_run_seconds": (("accuracy", "stability"), None),
            "stiffnesses": (("stability",), None), "max_steps": (("stability",), 400), "bisections": (("stability",), 8)}


def _validate(args) -> None:
    """Raises SceneError (one line) for an option value no benchmark can use, or an option this benchmark
    does not read."""
    for name, (kinds, default) in _READ_BY.items():
        if args.kind not in kinds and getattr(args, name, default) not in (None, default):
            raise SceneError(f"bench {args.kind}: --{name.replace('_', '-')} applies to bench {', '.join(kinds)}")
    for name, least in _MINIMA.items():
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and v < least:
                raise SceneError(f"bench --{name.replace('_', '-')} must be >= {least}, got {v}")
    for name in _POSITIVE:
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SceneError(f"bench --{name.replace('_', '-')} must be finite and > 0, got {v}")
    if args.kind == "accuracy":
        _check_problem_options(args)
    if args.kind in ("accuracy", "stability") and getattr(args, "duration", None) is not None:
        _check_sweep_steps(args)


#: The accuracy options that only some problems read, and which (``bench accuracy --problems spring
#: --duration 3`` ran the spring's own 5 s, in silence).
_PROBLEM_OPTIONS = {"duration": ("cloth", "stiff-cloth", "hanging-cloth-N"), "size": ("cloth",),
                    "stiffness": ("cloth",), "budget": ("hanging-cloth-N",)}


def _check_problem_options(args) -> None:
    names = args.problems or list(DEFAULT_PROBLEMS)
    kinds = {"hanging-cloth-N" if name.startswith("hanging-cloth-") else name for name in names}
    for option, readers in _PROBLEM_OPTIONS.items():
        if getattr(args, option, None) is not None and not kinds & set(readers):
            raise SceneError(f"bench accuracy: --{option} applies to the problem{'s' if len(readers) > 1 else ''} "
                             f"{', '.join(readers)}; the problems run ({', '.join(names)}) read none of it")


def _check_sweep_steps(args) -> None:
    """Refuses a ``--duration`` whose steps the precision cannot hold, before any work (``bench accuracy
    --duration 1e-300`` ran the other problems and the cloth's reference for minutes, then the cloth's first
    step was refused; ``bench stability`` ran the fixed-step solvers first): an accuracy sweep's steps go
    from a save interval (T / 10 at the most saves) down by 2^(levels - 1) at the most; the stability
    bench's adaptive solvers step by T / 10. Each must be a normal number of every precision run."""
    levels = 1
    if args.kind == "accuracy":
        levels = args.levels if args.levels is not None else (6 if getattr(args, "quick", False) else 12)
    finest = args.duration / 10 / 2.0 ** (levels - 1)
    how = f"T / 10 over 2^{levels - 1}" if levels > 1 else "T / 10"
    both = args.kind == "accuracy" and args.precision in (None, "both")
    for name in ["float32", "float64"] if both else [args.precision or "float32"]:
        tiny = float(np.finfo(name).tiny)
        if not finest >= tiny:
            raise SceneError(f"bench {args.kind} --duration {args.duration:g}: its steps go down to {finest:.3g} s "
                             f"({how}), below the smallest normal {name} number ({tiny:.3g}): the steps would be "
                             f"lost to rounding; give a longer --duration")


def _solver_name(text):
    key = text.lower().replace("_", "-")
    if key not in SOLVERS:
        raise argparse.ArgumentTypeError(f"unknown solver {text!r} (choose from: {', '.join(SOLVERS)})")
    return key


def _problem_name(text):
    try:
        return check_problem_name(text)
    except SceneError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


class _Parser(argparse.ArgumentParser):
    """Errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or _Parser(prog="particledyn bench", description=__doc__.split("\n")[0])
    p.add_argument("kind", choices=["throughput", "accuracy", "stability"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--precision", default=None, choices=["float32", "float64", "both"],
                   help="default: both for accuracy, float32 otherwise")
    p.add_argument("--out", default=None, metavar="DIR", help="folder for the result files (checked before running)")
    p.add_argument("--force", action="store_true", help="replace result files that already exist under --out")
    p.add_argument("--solvers", type=_csv_list(_solver_name, "solver names"), default=None,
                   help="comma-separated solver names (default: all)")
    p.add_argument("--repeats", type=_number(int), default=None,
                   help="timed runs per point, median taken (default 5; accuracy --quick: 1)")
    p.add_argument("--quick", action="store_true", help="small problems and few points (accuracy: under a minute)")
    p.add_argument("--max-run-seconds", type=_number(float), default=None,
                   help="wall-time cap per run (accuracy: default 20 s, --quick 0.5 s; stability: 10 s, --quick 2 s)")
    # throughput
    p.add_argument("--sizes", type=_csv_list(_number(int), "cloth sizes >= 2"), default=None,
                   help="cloth sizes, particles per side >= 2 (throughput; default 32,64)")
    p.add_argument("--steps", type=_number(int), default=20, help="steps per timed run (throughput)")
    p.add_argument("--watchdog-every", type=_number(int), default=50,
                   help="finiteness check interval (throughput)")
    # accuracy
    p.add_argument("--problems", type=_csv_list(_problem_name, "problem names"), default=None,
                   help=f"accuracy problems (default: {', '.join(DEFAULT_PROBLEMS)}; also "
                   f"{', '.join(p for p in PROBLEMS if p not in DEFAULT_PROBLEMS)}: the built-in scene, "
                   "every solver that can run it)")
    p.add_argument("--size", type=_number(int), default=None,
                   help="cloth particles per side (accuracy: the non-stiff cloth, default 32, --quick 8; "
                   "stability: 12)")
    p.add_argument("--stiffness", type=_number(float), default=None,
                   help="spring stiffness of the non-stiff cloth [N/m] (accuracy; default 50)")
    p.add_argument("--duration", type=_number(float), default=None,
                   help="simulated time [s] (accuracy: the cloths, default 1, the hanging cloths 0.05; "
                   "stability: 0.25)")
    p.add_argument("--levels", type=_number(int), default=None,
                   help="most points of a fixed-step sweep dt0 / 2^(j/q), q ~ order/2; a sweep also ends at its "
                   "error floor or the time cap (accuracy; default 12, --quick 6)")
    p.add_argument("--tolerances", type=_csv_list(_number(float), "tolerances"), default=None,
                   help="rtol values of the tolerance sweeps (accuracy; default 1e-2 .. 1e-10)")
    p.add_argument("--budget", type=_number(float), default=None,
                   help="wall-time budget [s] of each hanging cloth's study, its reference included (accuracy; "
                   "default 150 s at 64, 240 s at 128, 100 s at 256, 430 s from 512 on; what does not fit is listed as "
                   "skipped, with why)")
    p.add_argument("--no-peer", action="store_true", help="skip the SciPy peers (accuracy)")
    p.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                   help="time the summary and plots use: wall time (default) or the process's CPU time (accuracy)")
    # stability
    p.add_argument("--stiffnesses", type=_csv_list(_number(float), "stiffnesses"), default=None,
                   help="spring stiffnesses [N/m] (stability; default 1e2,1e4)")
    p.add_argument("--max-steps", type=_number(int), default=400,
                   help="most steps per stability trial")
    p.add_argument("--bisections", type=_number(int), default=8,
                   help="bisection steps per stability limit (stability)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except SceneError as e:
        print(f"particledyn bench: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2


def _check_out(args, files: list[str]) -> None:
    """Refuses an --out folder that cannot be created or written, or that holds result files
    already (without --force), before any benchmark runs."""
    if args.out is None:
        if getattr(args, "force", False):  # (an option that changes nothing is refused, never dropped in silence)
            raise SceneError("bench: --force lets --out replace existing result files: give it with --out DIR")
        return
    if args.out == "":
        raise SceneError("bench: --out is empty (give a folder)")
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise SceneError(f"bench: cannot create the --out folder {args.out!r}: {e.strerror or e}") from None
    if not os.path.isdir(args.out):
        raise SceneError(f"bench: --out {args.out!r} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=args.out):
            pass
    except OSError as e:
        raise SceneError(f"bench: cannot write into --out {args.out!r}: {e.strerror or e}") from None
    existing = [f for f in files if os.path.exists(os.path.join(args.out, f))]
    if existing and not getattr(args, "force", False):
        raise SceneError(f"bench: {os.path.join(args.out, existing[0])} exists (use --force to replace it)")


def _defaults(args) -> None:
    """Fills in the per-benchmark defaults of the options left unset."""
    quick = getattr(args, "quick", False)
    if getattr(args, "solvers", None) is None and args.kind != "accuracy":  # (accuracy: each problem's solvers)
        args.solvers = list(SOLVERS)
    if getattr(args, "precision", None) is None and args.kind != "accuracy":
        args.precision = "float32"
    if args.kind != "accuracy" and args.precision == "both":
        raise SceneError(f"bench {args.kind}: --precision both is for accuracy only (choose float32 or float64)")
    if args.kind == "throughput":
        args.sizes = args.sizes or ([8, 16] if quick else [32, 64])
        args.repeats = args.repeats or (2 if quick else 5)
    if args.kind == "stability":
        args.size = args.size or (6 if quick else 12)
        args.duration = args.duration or 0.25
        args.stiffnesses = args.stiffnesses or ([1e2] if quick else [1e2, 1e4])
        if quick:
            args.bisections = min(args.bisections, 4)
            args.max_steps = min(args.max_steps, 200)
        if args.max_run_seconds is None:
            args.max_run_seconds = 2.0 if quick else 10.0


def run(args) -> int:
    wp.config.quiet = True
    for key, value in dict(quick=False, force=False, no_peer=False, problems=None, tolerances=None,
                           max_run_seconds=None, levels=None, size=None, duration=None, stiffness=None, budget=None,
                           stiffnesses=None, sizes=None, repeats=None, precision=None).items():
        if not hasattr(args, key):
            setattr(args, key, value)
    _validate(args)
    _defaults(args)
    resolve_device(args.device)  # a bad device is one line before anything runs
    if args.kind == "accuracy":
        names = args.problems or list(DEFAULT_PROBLEMS)
        _check_out(args, output_files(names))
        study = work_precision(args)
        print_summary(study)
        if args.out:
            written = write_outputs(study, args.out)
            for path in written:
                print(f"wrote {path}")
            if args.force:  # an earlier study's plots (other problems; or none drawn now) are not left beside these
                for path in earlier_outputs(args.out, written):
                    os.remove(path)
                    print(f"removed {path} (an earlier study's)")
        return 0
    _check_out(args, [f"{args.kind}.csv"])
    rows = {"throughput": throughput, "stability": stability_limits}[args.kind](args)
    _print_table(rows, f"{args.kind} on {device_name(args.device)} (warp {wp.config.version})")
    if args.out:
        path = os.path.join(args.out, f"{args.kind}.csv")
        _write_csv(rows, path)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
