"""Where a fused step's time goes, and what the launch configuration changes (a GPU session's probe).

Part ``steps``: the bench cloth's symplectic Euler and RK4 steps replayed from graphs of 64 steps,
for each variant: the springs' walk (ELL loading a group's slots and other ends' states ahead, ELL
loading only the slots ahead, CSR), threads per block (``--blocks``) and, for RK4, stage kernels
specialized per kind of stage (``_FusedRungeKutta.specialize``) or one kernel for all stages.

Part ``launches``: each launch of one step (and of one CG iteration for implicit Euler on the
stiff bench cloth of ``implicit_scale.py``), timed alone: a graph of ``--reps`` copies of it,
replayed, so each is its GPU time plus a graph node's overhead. For implicit Euler the CG kernels
are made to run (the solve's flags set to running), in each variant of ``--cg`` (CG_VARIANTS:
the registers capped by launch bounds, the walks).

    python benchmarks/gpu_explore.py --device cuda:0 --size 1024
    python benchmarks/gpu_explore.py --device cpu --size 64 --reps 5   (a smoke test)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

import particledyn as pd
from particledyn import stepper as stepper_module
from particledyn.bench import cloth_scene, device_name
from particledyn.kernels.solvers import cg as cg_kernels
from particledyn.kernels.solvers import implicit as implicit_kernels
from particledyn.kernels.stepper import NO_BLOWUP
from particledyn.solvers import explicit, make_solver
from particledyn.solvers import implicit as implicit_solver
from particledyn.solvers.cg import PCG

sys.path.insert(0, str(Path(__file__).resolve().parent))
from implicit_scale import fresh, stiff_bench_cloth  # noqa: E402

wp.config.quiet = True

_block = {"dim": None}
_record = stepper_module.Stepper.record


def _record_with_block(self, kernel, inputs):
    if _block["dim"] is None:
        return _record(self, kernel, inputs)
    return wp.launch(kernel, dim=self.system.particle_count, inputs=inputs, device=self.device,
                     block_dim=_block["dim"], record_cmd=True).launch


stepper_module.Stepper.record = _record_with_block


def graph_time(launches, device, reps: int, repeats: int = 5) -> float:
    """Median seconds of one pass over ``launches``, from a replayed graph of ``reps`` passes."""
    with wp.ScopedCapture(device=device, force_module_load=False) as capture:
        for _ in range(reps):
            for launch in launches:
                launch()
    wp.capture_launch(capture.graph)
    wp.synchronize_device(device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        wp.capture_launch(capture.graph)
        wp.synchronize_device(device)
        times.append((time.perf_counter() - t0) / reps)
    return statistics.median(times)


def step_time(system, solver, dt, steps: int, repeats: int) -> float:
    system.run(solver, dt, steps)  # compile, capture
    wp.synchronize_device(system.device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        system.run(solver, dt, steps)
        wp.synchronize_device(system.device)
        times.append((time.perf_counter() - t0) / steps)
    return statistics.median(times)


#: The springs' GPU walks compared: (label, layout, what the ELL walks load ahead).
WALKS = (("ell, states ahead", "ell", "states"), ("ell, slots ahead", "ell", "slots"),
         ("ell, one slot at a time", "ell", "none"), ("csr", "csr", "states"))


DEFAULT_PREFETCH = pd.Springs.ell_prefetch


def use_walk(layout: str, prefetch: str) -> None:
    pd.Springs.layouts["cuda"], pd.Springs.ell_prefetch = layout, prefetch


def part_steps(args) -> None:
    print(f"\n## steps: bench cloth {args.size} x {args.size}, float32, graphs of 64 steps, us per step\n")
    print("| solver | variant | us / step | / symplectic (same walk and block) |")
    print("| --- | --- | --- | --- |")
    builder = cloth_scene(args.size)
    steps = 64 * args.graphs
    base = {}
    # (solver, walk, block, specialized RK stages); the symplectic step of each walk and block is its base
    variants = []
    walks = [w for w in WALKS if args.walks == "all" or (w[1] == "ell" and w[2] in args.walks.split(","))]
    for walk in walks:
        variants += [("symplectic-euler", walk, 256, True), ("rk4", walk, 256, True), ("verlet", walk, 256, True)]
    if args.walks == "all":
        variants.append(("rk4", WALKS[0], 256, False))
    if WALKS[1] in walks:
        variants.append(("rk4", WALKS[1], 256, "positions stored"))  # (the specialized stages before)
    for block in args.blocks:
        if block != 256:
            variants += [("symplectic-euler", WALKS[0], block, True), ("rk4", WALKS[0], block, True)]
    system = builder.build(device=args.device)
    start = system.get_state()
    system.check_stability = False
    for name, walk, block, specialize in variants:
        _block["dim"] = None if block == 256 else block
        explicit._FusedRungeKutta.specialize = bool(specialize)
        explicit._FusedRungeKutta.positions_at_end = specialize != "positions stored"
        use_walk(*walk[1:])
        fresh(system, start)
        solver = make_solver(name)
        t = step_time(system, solver, 2e-4, steps, args.repeats)
        if name == "symplectic-euler":
            base[walk, block] = t
        variant = f"{walk[0]}, block {block}"
        if name == "rk4":
            variant += {True: ", specialized stages", False: ", one stage kernel"}.get(specialize, f", {specialize}")
        ratio = f"{t / base[walk, block]:.2f}x" if (walk, block) in base else "-"
        print(f"| {name} | {variant} | {t * 1e6:.1f} | {ratio} |", flush=True)
    _block["dim"] = None
    explicit._FusedRungeKutta.specialize = explicit._FusedRungeKutta.positions_at_end = True
    use_walk("ell", DEFAULT_PREFETCH)


def launch_names(launches) -> list[str]:
    out = []
    for launch in launches:
        kernel = getattr(getattr(launch, "__self__", None), "kernel", None)
        if kernel is not None:
            key = kernel.key.split("__locals__")[-1]
            out.append(key.rsplit("_", 1)[0] if key[-8:].isalnum() and "_" in key else key)
        else:
            out.append(getattr(launch, "__name__", "launch"))
    return out


def part_launches(args) -> None:
    print(f"\n## launches: each alone, {args.reps} copies in a graph, us per launch ({args.size} x {args.size})\n")
    print("| solver | layout | launch | us |")
    print("| --- | --- | --- | --- |")
    device = wp.get_device(args.device)
    system = cloth_scene(args.size).build(device=args.device)
    start = system.get_state()
    system.check_stability = False
    for name in ("symplectic-euler", "rk4"):
        fresh(system, start)
        solver = make_solver(name)
        system.run(solver, 2e-4, 2)
        st = system.stepper(solver, 2e-4)
        launches = st._launches(0, False)
        for label, launch in zip(launch_names(launches), launches):
            print(f"| {name} | ell | {label} | {graph_time([launch], device, args.reps) * 1e6:.1f} |", flush=True)
        print(f"| {name} | ell | the whole step | {graph_time(launches, device, args.reps) * 1e6:.1f} |", flush=True)
    del system
    system = stiff_bench_cloth(args.size).build(device=args.device)
    start = system.get_state()
    defaults = (pd.Springs.ell_prefetch, pd.Springs.start_prefetch, dict(implicit_kernels.MIN_BLOCKS))
    for variant in CG_VARIANTS[args.cg]:
        label, layout, prefetch, start_prefetch, prepare_blocks, product_blocks = variant
        use_walk(layout, prefetch)
        pd.Springs.start_prefetch = start_prefetch
        implicit_kernels.MIN_BLOCKS.update(prepare=prepare_blocks, product=product_blocks)
        implicit_solver._kernels.clear()
        fresh(system, start)
        solver = pd.ImplicitEuler(tol=1e-4, max_iter=1000)
        bodies = []
        loop = PCG.loop

        def keep(self, body, *, _bodies=bodies, _loop=loop, **options):
            _bodies.append((body, options.get("iterations", 1)))
            return _loop(self, body, **options)

        PCG.loop = keep
        try:
            system.run(solver, 2e-3, 2)
            st = system.stepper(solver, 2e-3)
            step = st._launches(0, False)
        finally:
            PCG.loop = loop
        fused, (body, iterations) = st._step, bodies[-1]
        pcg = fused.pcg
        wp.synchronize_device(device)

        names = launch_names(step)
        loop_at = next(k for k, name in enumerate(names) if name in ("run", "<lambda>"))

        def running(fresh_residual=False):
            # the solve made to run on: never converged (tol 0), from the step's first residual if asked
            st.flag.fill_(NO_BLOWUP)
            if fresh_residual:
                for launch in step[:loop_at]:
                    launch()
            scal = pcg.scal.numpy()
            scal[cg_kernels.TOL2] = 0.0
            pcg.scal.assign(scal)
            pcg.flags.assign(np.array([0, cg_kernels.RUNNING, 1], dtype=np.int32))  # (an update ran)
            pcg.cond.fill_(1)

        total = 0.0
        first = body[:len(body) // iterations]  # one iteration's launches
        for name, launch in zip(launch_names(first), first):
            running()
            t = graph_time([launch], device, args.reps)
            total += t
            print(f"| implicit-euler | {label} | CG: {name} | {t * 1e6:.1f} |", flush=True)
        print(f"| implicit-euler | {label} | CG: sum of one iteration's launches | {total * 1e6:.1f} |", flush=True)
        running(fresh_residual=True)
        copies = max(1, 20 // iterations)  # 20 iterations a replay, 120 in all: the solve still running
        t = graph_time(body, device, copies) / iterations
        done = int(pcg.flags.numpy()[cg_kernels.DONE])
        print(f"| implicit-euler | {label} | CG: one iteration in one graph | {t * 1e6:.1f}"
              f"{'' if done == cg_kernels.RUNNING else f' (stopped early: {done})'} |", flush=True)
        for name, launch in zip(names, step):
            if name in ("run", "<lambda>"):
                continue  # the CG loop itself
            running()
            if "finish" in name:
                pcg.flags.assign(np.array([10, cg_kernels.CONVERGED, 0], dtype=np.int32))
            print(f"| implicit-euler | {label} | step: {name} | {graph_time([launch], device, args.reps) * 1e6:.1f} |",
                  flush=True)
    use_walk("ell", defaults[0])
    pd.Springs.start_prefetch = defaults[1]
    implicit_kernels.MIN_BLOCKS.update(defaults[2])
    implicit_solver._kernels.clear()


#: Implicit Euler's variants that the launches part times: (label, springs layout, ELL prefetch of
#: the force and product walks, of the step's start, blocks per SM the start and the product
#: kernels are compiled to fit: kernels.solvers.implicit.MIN_BLOCKS).
CG_VARIANTS = {
    "default": (("slots, start one slot at a time, 5 blocks / SM", "ell", "slots", "none", 5, 5),),
    "bounds": (("slots, start one slot at a time", "ell", "slots", "none", None, None),
               ("slots, start one slot at a time, start 5 blocks / SM", "ell", "slots", "none", 5, None),
               ("slots, start 4 blocks / SM, product 5", "ell", "slots", "none", 4, 5),
               ("slots, start 5 blocks / SM, product 5", "ell", "slots", "none", 5, 5),
               ("slots, start slots ahead, 5 blocks / SM", "ell", "slots", "slots", 5, None)),
    "walks": tuple((label, layout, prefetch, prefetch, None, None) for label, layout, prefetch in WALKS),
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--parts", default="launches,steps")
    p.add_argument("--blocks", default="256,128,512")
    p.add_argument("--walks", default="all", help="the ELL walks the steps part times (e.g. slots,none), or all")
    p.add_argument("--reps", type=int, default=50, help="copies of a launch per graph")
    p.add_argument("--cg", default="default", choices=list(CG_VARIANTS), help="implicit Euler's variants (launches)")
    p.add_argument("--graphs", type=int, default=4, help="graphs of 64 steps per timed run")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    args.blocks = [int(b) for b in args.blocks.split(",")]
    print(f"gpu_explore on {device_name(args.device)}, warp {wp.config.version}")
    for part in args.parts.split(","):
        {"steps": part_steps, "launches": part_launches}[part](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
