"""A quick correctness check of the fast path on a CUDA device, for a GPU session before the test suite.

For each fused solver, on a cloth with every kind of force and a floor: the fast path
(``system.run``, eagerly and replaying graphs) against the reference (``solver.step``) on the same
device, and against the CPU's fast path. Prints the largest differences; exits 1 if the fast path
and the reference differ by more than float32 rounding over the run, or the graph replay differs
from eager stepping at all.

    python benchmarks/gpu_check.py --device cuda:0
"""

from __future__ import annotations

import argparse
import sys
import typing

import numpy as np
import warp as wp

import particledyn as pd

wp.config.quiet = True


@wp.func
def swirl(x: typing.Any, v: typing.Any, t: typing.Any):
    return type(x)(-x[2], type(x[0])(0.0), x[0]) * (type(x[0])(0.01) * wp.sin(t))


def scene(precision, device):
    b = pd.Builder()
    grid = b.add_cloth_grid(12, 12, 0.05, origin=(-0.3, 0.5, -0.3), mass=0.01, stiffness=200.0, damping=0.02)
    b.nail(grid[0, 0])
    rope = b.add_particles(np.array([[0.6 + 0.05 * k, 0.8, 0.0] for k in range(6)]), masses=0.01)
    b.add_springs(rope[:-1], rope[1:], 100.0, 0.01)
    b.add_angle_springs(rope[:-2], rope[1:-1], rope[2:], 0.01, 0.001)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.001))
    b.add_force(pd.Wind((0.5, 0.0, 0.2), 0.001))
    b.add_force(pd.Attractor((0.0, 1.0, 0.0), 1e-4))
    b.add_force(pd.Vortex((0.0, 0.0, 0.0), strength=1e-4))
    b.add_force(pd.Field(swirl))
    b.add_plane((0.0, 0.3, 0.0), (0.0, 1.0, 0.0), restitution=0.3, friction=0.4)
    return b.build(device=device, precision=precision)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--steps", type=int, default=256)
    args = p.parse_args(argv)
    ok = True
    for precision in ("float32", "float64"):
        tol = 1e-4 if precision == "float32" else 1e-10
        for name in ("symplectic-euler", "verlet", "euler", "midpoint", "rk4"):
            dt = 2e-4
            ref = scene(precision, args.device)
            fast = scene(precision, args.device)
            eager = scene(precision, args.device)
            cpu = scene(precision, "cpu")
            for s in (ref, fast, eager, cpu):
                s.check_stability = False
            solver = pd.make_solver(name)
            for _ in range(args.steps):
                solver.step(ref, dt)
            fast.run(pd.make_solver(name), dt, args.steps)
            st = eager.stepper(e := pd.make_solver(name), dt)
            st.graph_steps = 0
            eager.run(e, dt, args.steps)
            cpu.run(pd.make_solver(name), dt, args.steps)
            x_ref, x_fast, x_eager, x_cpu = (s.positions() for s in (ref, fast, eager, cpu))
            d_ref = float(np.abs(x_fast - x_ref).max())
            d_graph = float(np.abs(x_fast - x_eager).max())
            d_cpu = float(np.abs(x_fast - x_cpu).max())
            fused = fast.stepper(solver, dt).fused
            verdict = "ok" if d_ref <= tol and d_graph == 0.0 and fused else "FAIL"
            ok &= verdict == "ok"
            print(f"{precision} {name:17s} fused={fused} graph={fast.stepper(solver, dt).capturable} "
                  f"|fast - ref| {d_ref:.3g} ({'bits' if d_ref == 0 else 'rounding'})  |graph - eager| {d_graph:.3g}  "
                  f"|cuda - cpu| {d_cpu:.3g}  t {fast.time:.6g}/{ref.time:.6g}  {verdict}", flush=True)
    # the watchdog on the device: a blow-up inside a graph replay names its step and keeps the last good state
    b = pd.Builder()
    i = b.add_particle((0, 0, 0), mass=1.0)
    j = b.add_particle((1, 0, 0), (0.0, 1.0, 0.0), 1e-3)
    b.nail(i)
    b.add_spring(i, j, 1e6, rest_length=0.0)
    s = b.build(device=args.device)
    s.check_stability = False
    try:
        s.run(pd.SymplecticEuler(), 1e-2, 640)
        print("watchdog: no blow-up detected  FAIL")
        ok = False
    except pd.InstabilityError as e:
        good = bool(np.isfinite(s.positions()).all() and s.step_count == e.step - 1)
        print(f"watchdog: {e}  ->  last good state kept: {good}  {'ok' if good else 'FAIL'}")
        ok &= good
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
