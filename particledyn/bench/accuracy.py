"""Work-precision: error against run time for each solver (numerics.md's method)."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import warp as wp

from ..errors import InstabilityError, SceneError
from ..solvers import make_solver
from .common import cloth_scene, device_name

__all__ = ["work_precision"]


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
