"""Throughput: time per step of each solver on the benchmark cloth, against the memory floor.

Each (size, solver) is timed on the fast path (``system.run``: kernels generated for the scene;
on CUDA replaying captured graphs of ``graph_steps`` steps, and eagerly launched for comparison)
and on the reference path (``solver.step``, the Witkin loop). Compilation, allocation and graph
capture happen in a warm-up before the timed runs; each timed run ends with a device
synchronisation (and the watchdog's flag read).
"""

from __future__ import annotations

import statistics
import time

import warp as wp

from ..forces import Springs
from ..solvers import make_solver
from .common import cloth_scene, device_name

__all__ = ["throughput", "floor_bytes"]


def floor_bytes(system, solver_name: str) -> int:
    """The fewest bytes one step must move through memory on the fast path: each stage reads the
    state it evaluates and writes the next (x, v: 12 B each per component triple), the model
    arrays (mass, inverse mass, free flag) and the spring adjacency once (4 B neighbour + 4 B class
    per slot, 4 B offset per particle). Stage buffers of multi-stage solvers count once more each."""
    s = system.precision.np_dtype().itemsize
    n = system.particle_count
    slots = 2 * sum(getattr(f, "spring_count", 0) for f in system.forces)
    stages = {"euler": 1, "midpoint": 2, "rk4": 4, "symplectic-euler": 1, "verlet": 2}.get(solver_name, 1)
    per_stage = n * (6 * s) * 2 + n * 3 * s + slots * 8 + n * 4  # state in + out, model, adjacency
    extra = 0 if stages == 1 else n * 6 * s * 2 * (stages - 1)  # the stage sums / predictions, read and written
    return stages * per_stage + extra


def _time(run, steps: int, repeats: int, device) -> list[float]:
    run(steps)  # warm-up: compile, allocate, capture
    wp.synchronize_device(device)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(steps)
        wp.synchronize_device(device)
        out.append((time.perf_counter() - t0) / steps)
    return out


def throughput(args) -> list[dict]:
    rows = []
    device = wp.get_device(args.device)
    for size in args.sizes:
        system = cloth_scene(size).build(device=args.device, precision=args.precision)
        start = system.get_state()  # each (solver, mode) starts here: one build per size
        for name in args.solvers:
            modes = [("graph", 64), ("graph, csr", 64)] if device.is_cuda else []
            modes += [("eager", 0), ("reference", None)]
            for mode, graph_steps in modes:
                # the springs' GPU adjacency: ELL (the default) against CSR, for the record
                Springs.layouts["cuda"] = "csr" if mode.endswith("csr") else "ell"
                system.model_version += 1  # composed again with that layout
                system.set_state(start)
                system.time, system.step_count = 0.0, 0
                system.watchdog_every = args.watchdog_every  # every mode of every solver alike (--watchdog-every)
                solver = make_solver(name)
                limit = system.max_stable_dt(solver)
                system.check_stability = limit > 0.0
                if limit == 0.0:  # unstable at every dt on this cloth: timed anyway, over a few steps
                    limit = system.max_stable_dt(make_solver("verlet"))
                dt = 0.5 * min(limit, 1e-3)
                steps = max(2, int(args.steps))
                if mode == "reference":
                    def run(k, system=system, solver=solver, dt=dt):
                        for _ in range(k):
                            solver.step(system, dt)
                else:
                    stepper = system.stepper(solver, dt)
                    stepper.graph_steps = graph_steps
                    if graph_steps:
                        steps = max(steps, 4 * graph_steps) // graph_steps * graph_steps

                    def run(k, system=system, solver=solver, dt=dt):
                        system.run(solver, dt, k)
                times = _time(run, steps, args.repeats, device)
                med = statistics.median(times)
                fused = mode != "reference" and system.stepper(solver, dt).fused
                floor = floor_bytes(system, name)
                rows.append(dict(device=device_name(args.device), precision=args.precision, size=size,
                                 particles=system.particle_count,
                                 springs=sum(getattr(f, "spring_count", 0) for f in system.forces), solver=name,
                                 mode=mode if mode == "reference" or fused else f"{mode} (not fused)",
                                 us_per_step=med * 1e6, steps_per_s=1.0 / med,
                                 mparticle_steps_per_s=system.particle_count / med / 1e6,
                                 spread=(max(times) - min(times)) / med, floor_bytes_per_step=floor,
                                 achieved_gb_s=floor / med / 1e9))
                system.release_steppers()  # free this solver's buffers before the next
    Springs.layouts["cuda"] = "ell"
    return rows
