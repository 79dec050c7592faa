"""Implicit Euler at scale: the time per CG iteration and per 20-iteration step on the fast path.

The scene is the benchmark cloth (``bench.cloth_scene``: size x size, structural, shear and bend
springs, top row nailed, gravity), made stiff like ``scenes/stiff.py``: ks / m = 2e6, damping
ratio 0.05. Each configuration is timed through ``system.run`` (the fast path: one launch for
f0, b and the preconditioner, the CG loop on the device, one launch for the update), eagerly
(``Stepper(graph_steps=0)``: the CG loop is still one graph launch where graphs have while nodes)
and replaying graphs of 64 steps (CUDA graphs; Warp's CPU graphs on the CPU); compile, allocation
and capture are excluded; median of --repeats.

A step costs T = T0 + k t_iter for k CG iterations. The script times the same scene at two
tolerances (different k), reads the iterations from ``solver.total_iterations``, and fits t_iter
(per iteration) and T0 (the rest of the step); the 20-iteration step is T0 + 20 t_iter. The
memory floor counts the bytes an iteration must move (the product reads x, p, the masses, the
filter and the adjacency, and writes q; the update reads r, q, P and writes r, z; the direction
reads z, p, dv and writes p, dv) and the bandwidth that the measured t_iter implies.

    python benchmarks/implicit_scale.py --device cuda:0 --sizes 256,1024
    python benchmarks/implicit_scale.py --device cuda:0 --sizes 1024 --per-pass 1,2,4
    python benchmarks/implicit_scale.py --device cpu --sizes 32,64 --repeats 3
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import NamedTuple

import warp as wp

import particledyn as pd
from particledyn.bench import cloth_scene, device_name
from particledyn.precision import resolve_device
from particledyn.solvers.cg import PCG
from particledyn.stepper import Stepper

STIFFNESS_PER_MASS = 2.0e6
MASS = 0.01
DAMPING_RATIO = 0.05


class Config(NamedTuple):
    """A configuration of the fast path's CG."""

    per_pass: int                  # PCG.iterations_per_pass

    def __str__(self) -> str:
        return f"{self.per_pass} per loop pass"


def use(config: Config) -> None:
    """Makes ``config`` the one the next fast path composed uses."""
    PCG.iterations_per_pass = config.per_pass


def stiff_bench_cloth(size: int):
    ks = STIFFNESS_PER_MASS * MASS
    return cloth_scene(size, stiffness=ks, mass=MASS, damping=2.0 * DAMPING_RATIO * math.sqrt(ks * MASS))


def floor_bytes(system) -> tuple[int, int]:
    """(bytes per CG iteration, bytes of the rest of a step: prepare and finish), at least: the
    springs' adjacency as the device walks it (ELL on CUDA: 4 B a slot, the width padded; else CSR:
    an int32 neighbour and class per slot and the offsets)."""
    n = system.particle_count
    springs = [f for f in system.forces if isinstance(f, pd.Springs)]
    if not system.device.is_cpu and pd.Springs.layouts["cuda"] == "ell":
        adjacency = sum(4 * f._ell_slots(system)[0] * n for f in springs)
    else:
        adjacency = sum(8 * f.incidence.slot_count + 4 * n for f in springs)
    s = system.precision.np_dtype().itemsize
    vec, sym = 3 * s, 6 * s
    product = n * (3 * vec + 2 * s) + adjacency        # x, p in; q out; mass, free
    direction = n * 5 * vec                            # z, p, dv in; p, dv out
    update = n * (4 * vec + sym)                       # r in and out; q in; z out; P (upper triangle)
    prepare = n * (6 * vec + sym + 3 * s) + 2 * adjacency
    finish = n * (5 * vec + s)
    return product + update + direction, prepare + finish


def timed_run(system, solver, dt: float, steps: int, repeats: int, graph_steps: int) -> tuple[float, float]:
    """(median seconds per step, mean CG iterations per step) of ``repeats`` runs of ``steps`` steps."""
    stepper = Stepper(system, solver, dt, graph_steps=graph_steps)
    stepper.run(max(steps, graph_steps) + 1)  # compile, allocate, capture; the first step is always eager
    wp.synchronize_device(system.device)
    times, iterations = [], []
    for _ in range(repeats):
        before = solver.total_iterations
        t0 = time.perf_counter()
        stepper.run(steps)
        wp.synchronize_device(system.device)
        times.append((time.perf_counter() - t0) / steps)
        iterations.append((solver.total_iterations - before) / steps)
    return statistics.median(times), statistics.fmean(iterations)


def fresh(system, start) -> None:
    """The system back at ``start``, its fast path composed again (with the current options)."""
    system.release_steppers()
    system.model_version += 1
    system.set_state(start)
    system.time, system.step_count = 0.0, 0


def measure(system, start, size: int, args, graph_steps: int) -> dict:
    points = []
    for tol in args.tols:
        fresh(system, start)  # each configuration from the same start, with its own stepper
        solver = pd.ImplicitEuler(tol=tol, max_iter=args.max_iter, preconditioner="jacobi")
        steps = graph_steps if graph_steps else args.steps
        points.append((tol, *timed_run(system, solver, args.dt, steps, args.repeats, graph_steps)))
    (_, t_a, k_a), (_, t_b, k_b) = points[0], points[-1]
    t_iter = (t_b - t_a) / (k_b - k_a) if k_b != k_a else math.nan
    t0 = t_a - k_a * t_iter
    per_iter, rest = floor_bytes(system)
    return dict(size=size, particles=system.particle_count, mode="graph" if graph_steps else "eager",
                points=points, t_iter=t_iter, t0=t0, step20=t0 + 20 * t_iter, bytes_iter=per_iter,
                bytes_rest=rest, gbps=per_iter / t_iter / 1e9 if t_iter > 0 else math.nan)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda:0" if wp.is_cuda_available() else "cpu")
    parser.add_argument("--sizes", default="256,1024", help="cloth sizes (particles per side), comma-separated")
    parser.add_argument("--precision", default="float32", choices=["float32", "float64"])
    parser.add_argument("--dt", type=float, default=2e-3, help="step [s] (h omega_max ~ 14 at 2e-3)")
    parser.add_argument("--tols", default="1e-2,1e-4", help="the two CG tolerances of the fit")
    parser.add_argument("--max-iter", type=int, default=5000)
    parser.add_argument("--steps", type=int, default=20, help="steps per timed eager run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--per-pass", default=str(PCG.iterations_per_pass),
                        help="CG iterations per pass of the while loop (PCG.iterations_per_pass), comma-separated: "
                        "one table row each")
    args = parser.parse_args(argv)
    try:
        resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"implicit_scale.py: {e}") from None
    args.sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    args.tols = [float(t) for t in args.tols.split(",") if t.strip()]
    args.configs = [Config(int(k)) for k in args.per_pass.split(",") if k.strip()]
    modes = [0, 64]  # eager; graphs of 64 steps (CUDA graphs, or Warp's CPU graphs)
    print(f"implicit Euler on the stiff bench cloth (ks/m = {STIFFNESS_PER_MASS:g}), {args.precision}, "
          f"dt = {args.dt:g} s, on {device_name(args.device)}, warp {wp.config.version}")
    print("| size | particles | mode | iterations / step at tol | ms / step | us / CG iteration | "
          "ms / 20-iteration step | rest of a step | bytes / iteration (floor) | implied GB/s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    built = {}
    for size, config, graph_steps in [(s, c, g) for s in args.sizes for c in args.configs for g in modes]:
        use(config)
        if size not in built:  # one build per size (a million particles take seconds to build)
            built.clear()
            system = stiff_bench_cloth(size).build(device=args.device, precision=args.precision)
            built[size] = (system, system.get_state())
        r = measure(*built[size], size, args, graph_steps)
        if len(args.configs) > 1:
            r["mode"] += f", {config}"
        its = ", ".join(f"{k:.1f} at {tol:g}" for tol, _, k in r["points"])
        ms = ", ".join(f"{t * 1e3:.3f}" for _, t, _ in r["points"])
        print(f"| {size} | {r['particles']:,} | {r['mode']} | {its} | {ms} | {r['t_iter'] * 1e6:.1f} | "
              f"{r['step20'] * 1e3:.3f} | {r['t0'] * 1e3:.3f} ms | {r['bytes_iter'] / 1e6:.1f} MB "
              f"(+{r['bytes_rest'] / 1e6:.1f} MB per step) | {r['gbps']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
