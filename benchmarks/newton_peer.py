"""Peer benchmark: particledyn against NVIDIA Newton on the same cloth, same device, same run.

The scene is a size x size spring cloth (structural, shear and bend springs, as
``Builder.add_cloth_grid`` makes it) hanging from one row under gravity, stepped with the same
method in both: semi-implicit (symplectic) Euler, Newton's ``SolverSemiImplicit`` against
``pd.SymplecticEuler`` on particledyn's fast path (``system.run``: the fused kernel; on CUDA the
stepper replays its own captured graphs). Both are timed eagerly and replaying CUDA graphs of K
steps; compile, allocation and capture are excluded; median of --repeats. After the timing both
simulate the same duration from the same start, and the table reports how far apart their final
states are (same method, so they should agree to float32 rounding).

    pip install newton==1.8.0   # not a dependency of particledyn
    python benchmarks/newton_peer.py --device cuda:0 --sizes 64,256,1024
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.bench import cloth_scene, device_name, newton_peer
from particledyn.precision import resolve_device


def build_newton(system, device):
    model, solver = newton_peer(system, device)
    state = {"a": model.state(), "b": model.state()}

    def step(dt):
        state["a"].clear_forces()
        solver.step(state["a"], state["b"], None, None, dt)
        state["a"], state["b"] = state["b"], state["a"]

    def positions():
        return state["a"].particle_q.numpy().copy()

    return step, positions, model


def timed(fn, steps, repeats, device):
    fn(3)  # warm-up: compile, allocate
    wp.synchronize_device(device)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        wp.synchronize_device(device)
        out.append((time.perf_counter() - t0) / steps)
    return statistics.median(out), (max(out) - min(out)) / statistics.median(out)


def graphed(step_once, k, device):
    """Returns fn(steps) that replays a captured graph of k steps (steps rounded to k)."""
    step_once()  # compile outside the capture
    wp.synchronize_device(device)
    with wp.ScopedCapture(device=device) as cap:
        for _ in range(k):
            step_once()
    return lambda steps: [wp.capture_launch(cap.graph) for _ in range(max(1, steps // k))]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--sizes", default="32,64")
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--graph-k", type=int, default=64)
    p.add_argument("--dt", type=float, default=2e-4)
    args = p.parse_args(argv)
    wp.config.quiet = True
    try:
        dev = resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"newton_peer.py: {e}") from None
    rows = []
    for size in [int(s) for s in args.sizes.split(",")]:
        b = cloth_scene(size)
        system = b.build(device=args.device)
        system.watchdog_every = 0  # compared without per-step host checks (checked after the run)
        solver = pd.SymplecticEuler()
        n_step, n_pos, model = build_newton(system, args.device)
        dt = args.dt

        stepper = system.stepper(solver, dt)

        def pd_steps(k):  # eager: the fused kernel launched step by step
            stepper.graph_steps = 0
            system.run(solver, dt, k)

        def pd_graph(k):  # the stepper's own graphs of graph_k steps
            stepper.graph_steps = args.graph_k
            system.run(solver, dt, k)

        def nt_steps(k):
            for _ in range(k):
                n_step(dt)

        r = dict(size=size, particles=system.particle_count, springs=system.forces[0].spring_count)
        r["pd_ms"], r["pd_spread"] = timed(pd_steps, args.steps, args.repeats, dev)
        r["newton_ms"], r["newton_spread"] = timed(nt_steps, args.steps, args.repeats, dev)
        if dev.is_cuda:
            r["pd_graph_ms"], _ = timed(pd_graph, 8 * args.graph_k, args.repeats, dev)
            r["newton_graph_ms"], _ = timed(graphed(lambda: n_step(dt), args.graph_k, dev),
                                            args.graph_k, args.repeats, dev)
        for k in [k for k in list(r) if k.endswith("_ms")]:
            r[k] *= 1e3
        r["speedup_eager"] = r["newton_ms"] / r["pd_ms"]
        if "pd_graph_ms" in r:
            r["speedup_graph"] = r["newton_graph_ms"] / r["pd_graph_ms"]
        # agreement: the same duration from the same start
        fresh = b.build(device=args.device)
        n_step2, n_pos2, _ = build_newton(fresh, args.device)
        fresh.run(pd.SymplecticEuler(), dt, 200)
        for _ in range(200):
            n_step2(dt)
        r["max_diff_m"] = float(np.abs(fresh.positions() - n_pos2()).max())
        rows.append(r)
    print(f"\nparticledyn vs Newton (semi-implicit Euler, float32) on {device_name(args.device)}, "
          f"warp {wp.config.version}, newton {__import__('newton').__version__}")
    keys = list(rows[0])
    print("  ".join(f"{k:>14}" for k in keys))
    for r in rows:
        print("  ".join(f"{r.get(k, float('nan')):>14.4g}" if isinstance(r.get(k), float) else f"{r.get(k):>14}" for k in keys))


if __name__ == "__main__":
    main()
