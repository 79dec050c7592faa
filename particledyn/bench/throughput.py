"""Throughput: time per step of each solver on the benchmark cloth, against the memory floor."""

from __future__ import annotations

import statistics

from ..solvers import make_solver
from .common import cloth_scene, device_name, time_steps

__all__ = ["throughput"]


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
            limit = system.max_stable_dt(solver)
            if limit == 0.0:  # unstable at every dt here: timed anyway, over a few steps
                system.check_stability = False
                limit = system.max_stable_dt(make_solver("verlet"))
            dt = 0.5 * min(limit, 1e-3)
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
