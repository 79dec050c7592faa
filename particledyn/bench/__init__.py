"""Benchmarks: throughput, work-precision (error against run time) and stability.

    particledyn bench throughput [--device D] [--sizes 32,128,512] [--solvers rk4,verlet] [--out DIR]
    particledyn bench accuracy   [--device D] [--size 16] [--duration 0.5] [--out DIR]
    particledyn bench stability  [--device D] [--out DIR]

Each prints a table (and writes CSV under --out). Timings exclude compilation and allocation
(warm-up steps first), synchronize the device, and take the median of --repeats runs; the device
name is printed with every table. Compare numbers only within one run on one device.
"""

from __future__ import annotations

import argparse
import csv
import os

import warp as wp

from ..solvers import SOLVERS, make_solver
from .accuracy import _plot_work_precision, work_precision
from .common import cloth_scene, device_name, newton_peer, time_steps
from .stability import stability_limits
from .throughput import throughput

__all__ = ["main", "run", "build_parser", "cloth_scene", "newton_peer", "device_name", "time_steps", "throughput",
           "work_precision", "stability_limits"]


def _print_table(rows: list[dict], title: str) -> None:
    if not rows:
        return
    keys = list(rows[0].keys())
    for r in rows:
        keys += [k for k in r if k not in keys]

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    cells = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    print(f"\n{title}")
    print("  ".join(k.ljust(w) for k, w in zip(keys, widths)))
    for c in cells:
        print("  ".join(v.ljust(w) for v, w in zip(c, widths)))


def _write_csv(rows, path):
    if not rows:
        return
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _csv_list(kind):
    return lambda s: [kind(v) for v in s.split(",") if v]


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="particledyn bench", description=__doc__.split("\n")[0])
    p.add_argument("kind", choices=["throughput", "accuracy", "stability"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--precision", default="float32", choices=["float32", "float64"])
    p.add_argument("--out", default=None, help="folder for CSV files (and the work-precision plot)")
    p.add_argument("--solvers", type=_csv_list(str), default=None, help="comma-separated solver names")
    p.add_argument("--repeats", type=int, default=5)
    # throughput
    p.add_argument("--sizes", type=_csv_list(int), default=[32, 64], help="cloth sizes (throughput)")
    p.add_argument("--steps", type=int, default=20, help="steps per timed run (throughput)")
    p.add_argument("--watchdog-every", type=int, default=50, help="finiteness check interval (throughput)")
    # accuracy
    p.add_argument("--size", type=int, default=12, help="cloth size (accuracy, stability)")
    p.add_argument("--stiffness", type=float, default=200.0)
    p.add_argument("--duration", type=float, default=0.25)
    p.add_argument("--dt0", type=float, default=4e-3)
    p.add_argument("--levels", type=int, default=5, help="dt0 / 2^j for j < levels")
    # stability
    p.add_argument("--stiffnesses", type=_csv_list(float), default=[1e2, 1e4])
    p.add_argument("--max-steps", type=int, default=400)
    p.add_argument("--bisections", type=int, default=8)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args)


def run(args) -> int:
    wp.config.quiet = True
    if args.solvers is None:
        args.solvers = [s for s in SOLVERS if s != "rk45"] if args.kind != "stability" else list(SOLVERS)
    for s in args.solvers:
        make_solver(s)  # validates names (SceneError)
    rows = {"throughput": throughput, "accuracy": work_precision, "stability": stability_limits}[args.kind](args)
    _print_table(rows, f"{args.kind} on {device_name(args.device)} (warp {wp.config.version})")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        _write_csv(rows, os.path.join(args.out, f"{args.kind}.csv"))
        if args.kind == "accuracy" and _plot_work_precision(rows, os.path.join(args.out, "work_precision.png")):
            print(f"plot: {os.path.join(args.out, 'work_precision.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
