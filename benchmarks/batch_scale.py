"""Batches of worlds: world-steps/s and particle-steps/s against the number of worlds and their size,
beside one big cloth of the same particle count, and Newton's replicated worlds.

Each batch is ``worlds`` cloths of ``size x size`` (benchmarks' cloth scene: structural, shear and
bend springs, hanging from one row under gravity) with a per-world stiffness scale, stepped by
``pd.Batch.run`` with symplectic Euler (on CUDA: captured graphs of 64 steps). Build time is the
batch's construction with its kernels already compiled (compilation is reported apart); memory is
the batch's device arrays per world (state buffers, clocks, watchdog, varied parameters, solver
work arrays), the topology being stored once; Newton's is its model's and two states' device
arrays (topology replicated per world). Times: after a warm-up, the median of --repeats on a GPU,
the least process time on the CPU.

    python benchmarks/batch_scale.py --device cuda:0                 # the targets' table
    python benchmarks/batch_scale.py --device cuda:0 --newton        # and Newton's replicate
    python benchmarks/batch_scale.py --device cpu --configs 64x16 --baseline 128
    python benchmarks/batch_scale.py --device cuda:0 --configs 4096x32,16384x16 \
        --variants particle/64/256,shared/0/256,shared/64/256,shared/0/1024,shared/0/128

--variants [FORM/]CAP/BLOCK,...: each configuration again with the batched symplectic step's form,
CUDA register cap (0: none) and block size, in the same process, against the same big cloth. FORM
``particle`` (the default): a thread a particle (``pd.Batch(shared_state=False)``; kernels/batch.py
SYMPLECTIC_MAX_REGISTERS, CUDA_BLOCK_DIM); ``shared``: one block a world, the world's x and v in
shared memory (``shared_state=True``; SHARED_MAX_REGISTERS, SHARED_BLOCK_DIM: the block is
half the world's particles, two a thread, in whole warps up to BLOCK). A variant that repeats another for a configuration
(the same block) is skipped; one that fails (a block too large for its registers) prints its error.
Without --variants: the kernels' own settings and the batch's own choice of form. Column "= alone":
whether the batch's first and last worlds hold, after the timings, the bits of the same scenes run
alone on the device for as many steps.

Targets (H100, float32): 4096 x 32^2 in <= 0.8x the step of one 2048^2 cloth; 16384 x 16^2 likewise;
build of 4096 worlds <= 1 s. CPU: 64 x 16^2 >= 0.8x the particle-steps/s of one 128^2 cloth.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.bench import cloth_scene, device_name
from particledyn.precision import resolve_device


def _sync(device):
    wp.synchronize_device(device)


def timed(fn, repeats: int, device) -> float:
    """Median wall time of fn on a GPU; on the CPU (Warp's CPU kernels run on one thread) the least
    process time, which other processes on a shared machine do not inflate."""
    cpu = wp.get_device(device).is_cpu
    clock = time.process_time if cpu else time.perf_counter
    out = []
    for _ in range(repeats):
        _sync(device)
        t0 = clock()
        fn()
        _sync(device)
        out.append(clock() - t0)
    return min(out) if cpu else statistics.median(out)


def batch_bytes(batch: pd.Batch) -> int:
    """Device bytes of the batch's own arrays (not the template's topology)."""
    total = 0
    for s in batch.shards:
        arrays = [*s._x, *s._v, *s._clock, s.flag, s.acc, s.mass, s.inv_mass, s.x0, s.v0, s.h_world, s.dt_world,
                  s.fresh, *s._rows.values(), *[a for a in s._work.values() if isinstance(a, wp.array)]]
        total += sum(a.capacity for a in arrays)
    return total


def solo_bytes(size: int, device, dt: float) -> int:
    """Device bytes of one world run alone that a batch keeps per world: the stepper's two state
    buffers, clocks, watchdog flag, scatter accumulator and external-force array."""
    system = cloth_scene(size).build(device=device)
    solver = pd.SymplecticEuler()
    system.run(solver, dt, 1)
    st = system.stepper(solver, dt)
    arrays = [*st._ys, *st._clocks, st.flag, st.acc, st.ext]
    return sum(a.capacity for a in arrays)


def run_batch(worlds: int, size: int, device, steps: int, repeats: int, dt: float, shared_state=None) -> dict:
    builder = cloth_scene(size)
    vary = {"stiffness_scale": np.linspace(0.8, 1.2, worlds)}
    t0 = time.perf_counter()
    batch = pd.Batch(builder, worlds, vary, device=device, shared_state=shared_state)
    batch.run("symplectic-euler", dt, 64)  # compile, capture
    _sync(device)
    first = time.perf_counter() - t0
    build = timed(lambda: pd.Batch(builder, worlds, vary, device=device, shared_state=shared_state), 3, device)
    t = timed(lambda: batch.run("symplectic-euler", dt, steps), repeats, device) / steps
    n = builder.particle_count
    assert batch.blown_up().size == 0, "a world blew up: lower dt"
    return {"step_us": t * 1e6, "world_steps": worlds / t, "particle_steps": worlds * n / t, "build_s": build,
            "compile_s": max(0.0, first - build), "bytes_world": batch_bytes(batch) / worlds,
            "particles": worlds * n, "shared": batch.shards[0].shared_state, "alone": same_as_alone(batch, dt)}


def same_as_alone(batch: pd.Batch, dt: float) -> bool:
    """Whether the first and last worlds hold the bits of the same scenes run alone on the device for as
    many steps (the check that a timed form computes what the solo step computes)."""
    for i in (0, batch.world_count - 1):
        builder, _ = batch.world_builder(i)
        system = builder.build(device=batch.shards[0].device, precision=batch.shards[0].precision)
        system.check_stability = False
        system.run(pd.SymplecticEuler(), dt, int(batch.step_counts()[i]))
        if not (np.array_equal(batch.positions(i), system.positions())
                and np.array_equal(batch.velocities(i), system.velocities())):
            return False
    return True


def run_solo(size: int, device, steps: int, repeats: int, dt: float) -> dict:
    system = cloth_scene(size).build(device=device)
    solver = pd.SymplecticEuler()
    system.run(solver, dt, 64)
    _sync(device)
    t = timed(lambda: system.run(solver, dt, steps), repeats, device) / steps
    return {"step_us": t * 1e6, "particle_steps": system.particle_count / t, "particles": system.particle_count}


def run_newton(worlds: int, size: int, device, steps: int, repeats: int, dt: float) -> dict:
    import newton

    system = cloth_scene(size).build(device="cpu", precision="float64")
    t0 = time.perf_counter()
    one = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    x = system.positions()
    one.add_particles(x.tolist(), system.velocities().tolist(),
                      np.where(system.nailed, 0.0, system.masses).tolist(), radius=[1e-3] * len(x))
    springs = next(f for f in system.forces if hasattr(f, "spring_count"))
    one.spring_indices.extend(springs.ends.reshape(-1).tolist())
    one.spring_stiffness.extend(springs.stiffness.tolist())
    one.spring_damping.extend(springs.damping.tolist())
    one.spring_control.extend([0.0] * springs.spring_count)
    one.spring_rest_length.extend(springs.rest_length.tolist())
    main = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    main.replicate(one, worlds)
    model = main.finalize(device=device)
    _sync(device)
    build = time.perf_counter() - t0
    model.particle_grid = None
    solver = newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False)
    state = {"a": model.state(), "b": model.state()}

    def step():
        state["a"].clear_forces()
        solver.step(state["a"], state["b"], None, None, dt)
        state["a"], state["b"] = state["b"], state["a"]

    step()
    _sync(device)
    k = 64
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as cap:
            for _ in range(k):
                step()
        graph = cap.graph

        def run():
            for _ in range(steps // k):
                wp.capture_launch(graph)
    else:
        def run():
            for _ in range(steps):
                step()
    t = timed(run, repeats, device) / (steps // k * k if wp.get_device(device).is_cuda else steps)
    return {"step_us": t * 1e6, "world_steps": worlds / t, "build_s": build,
            "bytes_world": newton_bytes(model, state.values()) / worlds}


def newton_bytes(model, states) -> int:
    """Device bytes of a Newton model's arrays and of the states it steps (each array once)."""
    seen, total = set(), 0
    for holder in (model, *states):
        for a in vars(holder).values():
            if isinstance(a, wp.array) and a.ptr is not None and a.ptr not in seen:
                seen.add(a.ptr)
                total += a.capacity
    return total


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--configs", help="WORLDSxSIZE,... (default: GPU 1x32,64x32,512x32,4096x32,16384x16; "
                   "CPU 1x16,16x16,64x16)")
    p.add_argument("--baseline", type=int, help="side of the one big cloth (default: GPU 2048, CPU 128)")
    p.add_argument("--steps", type=int, help="steps per timing (default: GPU 640, CPU 64)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dt", type=float, default=1e-4, help="time step [s] (default 1e-4: stable at every size here)")
    p.add_argument("--newton", action="store_true", help="also Newton's ModelBuilder.replicate on the same worlds")
    p.add_argument("--variants", help="[FORM/]CAP/BLOCK,...: the batched step's form (particle, shared), CUDA "
                   "register cap (0: none) and block size per row (default: the kernels' own, the batch's choice)")
    args = p.parse_args(argv)
    from particledyn.kernels import batch as batch_kernels

    variants = [parse_variant(v) for v in args.variants.split(",")] if args.variants else [(None, None, None)]
    pd.init_warp()
    try:
        cuda = resolve_device(args.device).is_cuda
    except pd.SceneError as e:
        raise SystemExit(f"batch_scale.py: {e}") from None
    configs = args.configs or ("1x32,64x32,512x32,4096x32,16384x16" if cuda else "1x16,16x16,64x16")
    baseline = args.baseline or (2048 if cuda else 128)
    steps = args.steps or (640 if cuda else 64)
    print(f"device: {device_name(args.device)}; symplectic Euler, float32, dt = {args.dt:g} s, {steps} steps a timing")
    solo = run_solo(baseline, args.device, steps, args.repeats, args.dt)
    print(f"one {baseline} x {baseline} cloth: {solo['step_us']:.1f} us/step, "
          f"{solo['particle_steps'] / 1e9:.3f} G particle-steps/s")
    cols = ["worlds", "size", "form cap/block", "= alone", "particles", "step us", "vs big", "M world-steps/s",
            "G particle-steps/s", "build s",
            "compile s", "KiB/world", "vs solo"] + (["Newton us", "Newton build s", "Newton KiB/world", "speed-up"] if args.newton else [])
    print("| " + " | ".join(cols) + " |")
    print("|" + " --- |" * len(cols))
    defaults = (batch_kernels.SYMPLECTIC_MAX_REGISTERS, batch_kernels.CUDA_BLOCK_DIM,
                batch_kernels.SHARED_MAX_REGISTERS, batch_kernels.SHARED_BLOCK_DIM)
    for cfg in configs.split(","):
        w, s = (int(t) for t in cfg.lower().split("x"))
        seen = set()
        for form, cap, block in variants:
            (batch_kernels.SYMPLECTIC_MAX_REGISTERS, batch_kernels.CUDA_BLOCK_DIM,
             batch_kernels.SHARED_MAX_REGISTERS, batch_kernels.SHARED_BLOCK_DIM) = defaults
            if form == "shared":
                batch_kernels.SHARED_MAX_REGISTERS, batch_kernels.SHARED_BLOCK_DIM = cap, block
                block = batch_kernels.shared_block_dim(s * s, not cuda)
            elif form == "particle":
                batch_kernels.SYMPLECTIC_MAX_REGISTERS, batch_kernels.CUDA_BLOCK_DIM = cap, block
            if form is not None and (form, cap, block) in seen:
                continue
            seen.add((form, cap, block))
            try:
                r = run_batch(w, s, args.device, steps, args.repeats, args.dt,
                              None if form is None else form == "shared")
            except Exception as e:  # noqa: BLE001 (a variant's failure is a row of the table)
                print(f"| {w} | {s} | {form}/{cap}/{block} | failed: {type(e).__name__}: {str(e)[:200]} |", flush=True)
                continue
            if form is None:  # the batch's own choice
                form = "shared" if r["shared"] else "particle"
                cap, block = (batch_kernels.SYMPLECTIC_MAX_REGISTERS, batch_kernels.CUDA_BLOCK_DIM)
                if r["shared"]:
                    cap, block = batch_kernels.SHARED_MAX_REGISTERS, batch_kernels.shared_block_dim(s * s, not cuda)
            cells = [w, s, f"{form} {cap}/{block}", "yes" if r["alone"] else "NO", r["particles"],
                     f"{r['step_us']:.1f}",
                     f"{r['step_us'] / solo['step_us']:.2f}",
                     f"{r['world_steps'] / 1e6:.3f}", f"{r['particle_steps'] / 1e9:.3f}", f"{r['build_s']:.3f}",
                     f"{r['compile_s']:.1f}", f"{r['bytes_world'] / 1024:.1f}",
                     f"{r['bytes_world'] / solo_bytes(s, args.device, args.dt):.2f}"]
            if args.newton:
                nr = run_newton(w, s, args.device, steps, args.repeats, args.dt)
                cells += [f"{nr['step_us']:.1f}", f"{nr['build_s']:.3f}", f"{nr['bytes_world'] / 1024:.1f}",
                          f"{nr['step_us'] / r['step_us']:.2f}"]
            print("| " + " | ".join(str(c) for c in cells) + " |", flush=True)
    if len(variants) > 1 or args.variants:  # the big cloth again: the same card's state at the end
        again = run_solo(baseline, args.device, steps, args.repeats, args.dt)
        print(f"one {baseline} x {baseline} cloth again: {again['step_us']:.1f} us/step")


def parse_variant(text: str) -> tuple:
    """``[FORM/]CAP/BLOCK`` -> (form, cap, block); FORM particle (the default) or shared."""
    parts = text.strip().split("/")
    form = parts.pop(0) if len(parts) == 3 else "particle"
    if form not in ("particle", "shared") or len(parts) != 2:
        raise SystemExit(f"batch_scale.py: a variant is [particle|shared/]CAP/BLOCK, got {text!r}")
    return form, int(parts[0]), int(parts[1])


if __name__ == "__main__":
    main()
