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
import math
import os
import statistics
import time

import numpy as np
import warp as wp

from .builder import Builder
from .errors import InstabilityError, SceneError
from .forces import Gravity
from .solvers import SOLVERS, make_solver

__all__ = ["main", "cloth_scene", "time_steps", "work_precision", "stability_limits"]


def cloth_scene(size: int, *, stiffness: float = 500.0, mass: float = 0.01, damping: float = 0.05,
                spacing: float | None = None) -> Builder:
    """A size x size cloth hanging from its first row under gravity (the benchmark scene)."""
    spacing = 1.0 / (size - 1) if spacing is None else spacing
    b = Builder()
    grid = b.add_cloth_grid(size, size, spacing, origin=(-0.5, 1.5, 0.0), mass=mass, stiffness=stiffness,
                            damping=damping, plane="xy")
    b.nail(grid[-1])
    b.add_force(Gravity((0.0, -9.81, 0.0)))
    return b


def newton_peer(system, device):
    """The same springs, masses and nails as a Newton 1.8 model with its SolverSemiImplicit.

    Newton is not a dependency: this imports it on demand. Gravity is -9.81 along y; nailed
    particles get zero mass (Newton's kinematic particles); particle contact is off.

    Returns:
        (model, solver)
    """
    import newton

    b = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    x = system.positions()
    b.add_particles(x.tolist(), system.velocities().tolist(),
                    np.where(system.nailed, 0.0, system.masses).tolist(), radius=[1e-3] * len(x))
    springs = next(f for f in system.forces if hasattr(f, "spring_count"))
    b.spring_indices.extend(springs.ends.reshape(-1).tolist())
    b.spring_stiffness.extend(springs.stiffness.tolist())
    b.spring_damping.extend(springs.damping.tolist())
    b.spring_control.extend([0.0] * springs.spring_count)
    b.spring_rest_length.extend(springs.rest_length.tolist())
    model = b.finalize(device=device)
    model.particle_grid = None  # no particle-particle contact: springs and gravity only
    return model, newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False)


def device_name(device) -> str:
    d = wp.get_device(device)
    return d.name if d.is_cuda else f"cpu ({os.cpu_count()} cores)"


def time_steps(system, solver, dt: float, steps: int, repeats: int, warmup: int = 3) -> list[float]:
    """Wall seconds of ``steps`` steps, ``repeats`` times, after ``warmup`` steps (compile, allocate)."""
    for _ in range(warmup):
        solver.step(system, dt)
    system.check_finite()  # the watchdog's kernel is compiled here, not inside a timed run
    wp.synchronize_device(system.device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            solver.step(system, dt)
        wp.synchronize_device(system.device)
        times.append(time.perf_counter() - t0)
    return times


def _bytes_per_eval(system) -> int:
    """The fewest bytes one deriv_eval must move through memory (read state once, write derivative once,
    read each spring's ends and parameters once)."""
    s = system.precision.np_dtype().itemsize
    n = system.particle_count
    springs = sum(getattr(f, "spring_count", 0) for f in system.forces)
    return n * (6 * s) + n * 6 * s + springs * (8 + 3 * s) + n * 2 * s  # x, v in; xdot, vdot out; springs; mass, free


def throughput(args) -> list[dict]:
    rows = []
    for size in args.sizes:
        b = cloth_scene(size)
        for name in args.solvers:
            system = b.build(device=args.device, precision=args.precision)
            system.watchdog_every = args.watchdog_every
            solver = make_solver(name)
            dt = 0.5 * min(system.max_stable_dt(make_solver("verlet")), 1e-3)
            steps = max(2, int(args.steps))
            times = time_steps(system, solver, dt, steps, args.repeats)
            med = statistics.median(times) / steps
            evals = getattr(solver, "evals_per_step", 1)
            floor = _bytes_per_eval(system) * evals
            rows.append(dict(device=device_name(args.device), precision=args.precision, size=size,
                             particles=system.particle_count,
                             springs=sum(getattr(f, "spring_count", 0) for f in system.forces), solver=name,
                             ms_per_step=med * 1e3, steps_per_s=1.0 / med,
                             mparticle_steps_per_s=system.particle_count / med / 1e6,
                             spread=(max(times) - min(times)) / statistics.median(times),
                             min_bytes_per_step=floor))
    return rows


def _rms_error(x, ref, size):
    return float(np.sqrt(np.mean(np.sum((x - ref) ** 2, axis=1))) / size)


def work_precision(args) -> list[dict]:
    """Final-time error against a float64 RK4 reference at a dt 8x below the smallest tested, per solver."""
    b = cloth_scene(args.size, stiffness=args.stiffness)
    T = args.duration
    dts = [args.dt0 / 2**j for j in range(args.levels)]
    ref_dt = dts[-1] / 8

    def run(name, dt, precision, repeat=1):
        system = b.build(device=args.device, precision=precision)
        system.watchdog_every = max(1, int(round(0.01 / dt)))
        solver = make_solver(name)
        steps = int(round(T / dt))
        solver.step(system, dt)  # warm-up (compile) on a throwaway system
        walls = []
        for _ in range(repeat):
            system = b.build(device=args.device, precision=precision)
            system.watchdog_every = max(1, int(round(0.01 / dt)))
            solver = make_solver(name)
            wp.synchronize_device(system.device)
            t0 = time.perf_counter()
            for _ in range(steps):
                solver.step(system, dt)
            wp.synchronize_device(system.device)
            walls.append(time.perf_counter() - t0)
        return system, statistics.median(walls), solver

    ref_sys, _, _ = run("rk4", ref_dt, "float64")
    ref = ref_sys.positions()
    check_sys, _, _ = run("rk4", ref_dt / 2, "float64")
    ref_err = _rms_error(check_sys.positions(), ref, 1.0)
    rows = []
    for name in args.solvers:
        for dt in dts:
            row = dict(device=device_name(args.device), precision=args.precision, solver=name, dt=dt,
                       size=args.size, reference_error=ref_err)
            try:
                system, wall, solver = run(name, dt, args.precision, args.repeats)
                row.update(error=_rms_error(system.positions(), ref, 1.0), wall_s=wall,
                           evals=system.eval_count, status="ok")
                if hasattr(solver, "last_iterations"):
                    row["cg_iterations_last"] = solver.last_iterations
            except (InstabilityError, SceneError, RuntimeError) as e:
                row.update(error=math.inf, wall_s=math.nan, evals=0, status=f"diverged: {type(e).__name__}")
            rows.append(row)
    return rows


def stability_limits(args) -> list[dict]:
    """Largest dt (bisection) at which each solver keeps a stiff cloth bounded, against the prediction."""
    rows = []
    for k in args.stiffnesses:
        b = cloth_scene(args.size, stiffness=k, damping=0.0)
        probe = b.build(device=args.device, precision=args.precision)
        w = probe.omega_max()
        for name in args.solvers:
            solver = make_solver(name)
            predicted = probe.max_stable_dt(solver)

            def stable(dt):
                system = b.build(device=args.device, precision=args.precision)
                system.blowup_limit = 1e3  # a cloth of size 1 m leaving a 1 km box has blown up
                system.watchdog_every = 10
                s = make_solver(name)
                try:
                    for _ in range(int(min(args.max_steps, max(50, args.duration / dt)))):
                        s.step(system, dt)
                    return True
                except (InstabilityError, RuntimeError):
                    return False

            lo, hi = 1e-7, 1.0
            if not stable(lo):
                found = 0.0
            elif stable(hi):
                found = math.inf
            else:
                for _ in range(args.bisections):
                    mid = math.sqrt(lo * hi)
                    lo, hi = (mid, hi) if stable(mid) else (lo, mid)
                found = lo
            rows.append(dict(device=device_name(args.device), solver=name, stiffness=k, omega_max=w,
                             predicted_dt=predicted, measured_dt=found,
                             ratio=(found / predicted) if predicted not in (0.0, math.inf) and found else math.nan))
    return rows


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


def _plot_work_precision(rows, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(7, 5))
    for name in dict.fromkeys(r["solver"] for r in rows):
        pts = [(r["wall_s"], r["error"]) for r in rows if r["solver"] == name and r["status"] == "ok" and r["error"] > 0]
        if pts:
            ax.loglog(*zip(*pts), "o-", label=name)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("RMS final-position error / cloth size")
    ax.set_title(f"work-precision on {rows[0]['device']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return True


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
