"""Iterations and time per implicit step against size and omega_max dt, block Jacobi against the
multigrid preconditioner, and the hierarchy's set-up time and memory (hanging cloth, float32).

    python benchmarks/stiff_scale.py --device cuda:0
    python benchmarks/stiff_scale.py --device cpu --sizes 32 64 128 256 --steps 5
    python benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 128 256 512 1024 --omega-dt 200
    python benchmarks/stiff_scale.py --device cuda:0 --profile --sizes 512 1024 --near-null rigid
    python benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 1024 --omega-dt 200 --preconditioners multigrid \
        --near-null rigid --mg coarse_precision=float64

``--near-null rigid|translations|auto`` picks the multigrid's near-null space (default: the
solver's, "auto"); ``--mg KEY=VALUE ...`` sets its other options (``multigrid.OPTIONS``:
``max_sweeps``, ``max_coarse``, ``coarse_precision`` = same | float64, ``sweeps``, ``smoother`` =
chebyshev | jacobi, ``chebyshev_lower``, ...).

With ``--profile`` each size is one multigrid step's pieces instead (after ``--warmup`` steps at
omega_max dt = the first ``--omega-dt``): the levels (rows, unknowns a node, blocks of A and P,
sweeps), the launches of one V-cycle and of one CG iteration by kernel, and on a CUDA device each
kernel's GPU time (Warp's activity timing, ``wp.timing_begin(cuda_filter=wp.TIMING_KERNEL |
wp.TIMING_MEMSET)``, the launches replayed one by one), then one V-cycle and one CG iteration as a
captured graph (CUDA events around its launch: the time a CG iteration really takes in the solve's
loop) and one whole step's activity (the refresh's kernels and copies, the CG loop's graph). On the
CPU only the counts mean something (the times are the host's).

With ``--motion`` each row is the real motion instead: the cloth from rest for ``--seconds`` of
simulated time (at most ``--max-steps`` steps), CG iterations per step mean / max / last over it,
the mean step time, and for the multigrid its set-up and mean refresh time.

For each size and each omega_max dt (and one step per frame, dt = 1/60 s) it runs ``--steps``
implicit Euler steps after one warm-up step (compilation and set-up excluded from the step times)
and prints a Markdown table: CG iterations per step (mean and max), time per step, and for the
multigrid its levels, set-up time (host planning plus the first refresh), refresh time, device
memory of the hierarchy, and the V-cycle's floor (bytes moved and launches per V-cycle, counted from
the levels' sizes). A run that does not converge is a row saying so.
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.scenes import FRAME_DT, get_scene


def fine_product_bytes(mg, s: int) -> int:
    """Bytes of one matrix-free product at the finest level at its floor (the fused ELL walk): per
    particle one int32 slot per coupling (the assembled row's off-diagonal blocks), x_i, v_i, p_i,
    the output, mass and nail flag; the neighbours' vectors from cache."""
    level = mg.levels[0]
    slots = level.A.nnz - level.n
    return slots * 4 + level.n * (4 * 3 * s + 2 * s)


def vcycle_floor(mg, matrix_free: bool | None = None) -> tuple[int, int]:
    """(bytes, launches) of one V-cycle at its floor: each kernel reads its matrix once (3x3 blocks
    and an int32 column each, the row offsets) and its vectors once, and writes its output once; the
    finest level's smoother and residual matrix-free where ``matrix_free`` (default: where the
    solve has the system's matrix-free product, ``mg.fine``)."""
    s = mg.precision.np_dtype().itemsize
    if matrix_free is None:
        matrix_free = getattr(mg, "fine", None) is not None
    total, launches = 0, 0 if matrix_free else 1  # the filter (the matrix-free finest smoother filters itself)
    levels = mg.levels
    for l, level in enumerate(levels[:-1]):
        n, A, P = level.n, level.A, level.P
        bs, bc = level.bs, levels[l + 1].bs
        block, vec, cvec, pblock = bs * bs * s + 4, bs * s, bc * s, bs * bc * s + 4
        R = P  # the restriction gathers P^T from P's blocks (and an int32 block index each)
        nc = levels[l + 1].n
        a = A.nnz * block + 4 * (n + 1)
        if l == 0 and matrix_free:  # (the product's own vectors counted in it: one vector fewer below)
            a = fine_product_bytes(mg, s) - n * 2 * vec
        sweeps = mg.level_sweeps(l)
        # pre: the first sweep from 0 (W, b -> x), sweeps - 1 full; residual; restrict; prolong; post sweeps
        total += n * (bs * bs * s + 2 * vec)
        total += (sweeps - 1 + 1 + sweeps) * (a + n * (bs * bs * s + 3 * vec))
        total += R.nnz * (pblock + 4) + 4 * (nc + 1) + n * vec + nc * cvec
        total += P.nnz * pblock + 4 * (n + 1) + nc * cvec + 2 * n * vec
        launches += 2 + 2 * sweeps + 1
    coarse = levels[-1]
    nc, bs = coarse.n, coarse.bs
    total += nc * nc * (bs * bs * s + 4) + 2 * nc * bs * s
    return total + levels[0].n * (3 * s + s), launches + 1


def refresh_floor(mg) -> tuple[int, int, int]:
    """(bytes, block products, launches) of one refresh at its floor, counted from the patterns: per
    level the smoothed prolongator (A's and T's blocks read, P's written; one product A_ij T_jc per
    term), A P (A's and P's blocks read, A P's written; one product A_ij P_jc a term) and
    P^T (A P) (P's and A P's read, A_c's written; one product P_iI^T (A P)_iJ a term), and the
    weighted inverse diagonals; the binary searches and the coarsest inverse left out."""
    s = mg.precision.np_dtype().itemsize
    total, products, launches = 0, 0, 0
    for l, level in enumerate(mg.levels[:-1]):
        A, P, gal = level.A, level.P, level.galerkin
        bs, bc = level.bs, mg.levels[l + 1].bs
        a_rows = np.diff(A.offsets.numpy()[: level.n + 1])
        a_cols = A.columns.numpy()[: A.nnz]
        p_rows = np.diff(P.offsets.numpy()[: level.n + 1])
        ap_rows = np.diff(gal.ap[0].numpy())
        ab, pb, cb = bs * bs * s + 4, bs * bc * s + 4, bc * bc * s + 4
        total += level.n * (bs * bs * s) * 2 + A.nnz * ab          # W from A's diagonal
        total += A.nnz * ab + level.n * pb + P.nnz * pb             # P = T - W (A T)
        total += A.nnz * ab + P.nnz * pb + len(gal.ap_values) * pb  # A P
        total += P.nnz * pb + len(gal.ap_values) * pb + gal.coarse.nnz * cb
        products += int(level.n + (p_rows[a_cols] > 0).sum())       # A T: T has one block a row
        products += int(p_rows[a_cols].sum())                       # A P
        products += int((p_rows * ap_rows).sum())                   # P^T (A P)
        launches += 3 + (2 if mg.rigid else 0) + 1
    return total, products, launches + 1


def iteration_floor(mg, matrix_free: bool | None = None) -> tuple[int, int]:
    """(bytes, launches) of one CG iteration at its floor: the V-cycle, the product q = S A p
    (matrix-free or the assembled matrix) and the CG's vector kernels (alpha, update, r . z, beta,
    direction: ~11 vectors and their partial sums)."""
    s = mg.precision.np_dtype().itemsize
    vec, level = 3 * s, mg.levels[0]
    if matrix_free is None:
        matrix_free = getattr(mg, "fine", None) is not None
    v_bytes, v_launches = vcycle_floor(mg, matrix_free)
    product = fine_product_bytes(mg, s) if matrix_free else \
        level.A.nnz * (9 * s + 4) + 4 * (level.n + 1) + level.n * (2 * vec + s)
    return v_bytes + product + 11 * level.n * vec, v_launches + 6


def run(size: int, omega_dt: float | None, preconditioner: str, steps: int, device: str, max_iter: int) -> dict:
    system = get_scene("hanging-cloth").builder(size=size).build(device=device)
    w = system.omega_max()
    h = FRAME_DT if omega_dt is None else omega_dt / w
    solver = pd.ImplicitEuler(preconditioner=preconditioner, max_iter=max_iter)
    row = {"size": size, "omega_dt": w * h, "dt": h, "pc": preconditioner}
    try:
        t0 = time.perf_counter()
        system.run(solver, h, 1)
        wp.synchronize_device(device)
        row["first"] = time.perf_counter() - t0
        iterations, times = [], []
        for _ in range(steps):
            t = time.perf_counter()
            system.run(solver, h, 1)
            wp.synchronize_device(device)
            times.append(time.perf_counter() - t)
            iterations.append(solver.last_iterations)
    except pd.InstabilityError as e:
        row["failed"] = str(e).split(":")[1][:60] if ":" in str(e) else str(e)[:60]
        return row
    row.update(mean=float(np.mean(iterations)), max=int(max(iterations)), step=float(np.median(times)))
    mg = getattr(solver, "_mg", None)
    if mg is not None and solver.uses_multigrid(system, h):
        row.update(levels=[level.n for level in mg.levels], setup=mg.setup_seconds, refresh=mg.refresh_seconds,
                   mib=mg.nbytes() / 2**20, floor=vcycle_floor(mg), complexity=mg.operator_complexity,
                   iteration=iteration_floor(mg), assembled=iteration_floor(mg, False))
    return row


def motion(size: int, omega_dt: float | None, preconditioner: str, seconds: float, max_steps: int, device: str,
           max_iter: int, refresh_every: int) -> dict:
    """The real motion: hanging-cloth from rest for ``seconds`` of simulated time (at most ``max_steps``
    steps), every step's CG iterations; the multigrid's set-up and mean refresh time."""
    system = get_scene("hanging-cloth").builder(size=size).build(device=device)
    w = system.omega_max()
    h = FRAME_DT if omega_dt is None else omega_dt / w
    steps = max(1, min(int(max_steps), round(seconds / h)))
    solver = pd.ImplicitEuler(preconditioner=preconditioner, max_iter=max_iter, refresh_every=refresh_every)
    row = {"size": size, "omega_dt": w * h, "dt": h, "pc": preconditioner, "steps": steps, "seconds": steps * h}
    iterations, times, refresh = [], [], []
    try:
        t0 = time.perf_counter()
        system.run(solver, h, 1)
        wp.synchronize_device(device)
        row["first"] = time.perf_counter() - t0
        iterations.append(solver.last_iterations)
        mg = getattr(solver, "_mg", None) if solver.uses_multigrid(system, h) else None
        for _ in range(steps - 1):
            t = time.perf_counter()
            system.run(solver, h, 1)
            wp.synchronize_device(device)
            times.append(time.perf_counter() - t)
            iterations.append(solver.last_iterations)
            if mg is not None:
                refresh.append(mg.refresh_seconds)
    except pd.InstabilityError as e:
        row["failed"] = f"step {len(iterations)}: " + (str(e).split(":")[1][:60] if ":" in str(e) else str(e)[:60])
        return row
    row.update(mean=float(np.mean(iterations)), max=int(max(iterations)), last=iterations[-1],
               step=float(np.mean(times)) if times else float("nan"), trace=iterations)
    if mg is not None:
        row.update(levels=[level.n for level in mg.levels], bs=mg.block_sizes, setup=mg.setup_seconds,
                   refresh=float(np.mean(refresh)) if refresh else mg.refresh_seconds, rfloor=refresh_floor(mg),
                   iteration=iteration_floor(mg))
    return row


def _launch_name(launch) -> str:
    """A recorded launch's kernel name (``Launch.launch``), or "memset" (an array's ``zero_``)."""
    owner = getattr(launch, "__self__", None)
    kernel = getattr(owner, "kernel", None)
    if kernel is not None:
        return kernel.key.split("__locals__")[-1].strip("_")
    return "memset" if getattr(launch, "__name__", "") in ("zero_", "fill_") else getattr(launch, "__name__", "?")


def _counts(launches) -> dict:
    counts: dict = {}
    for launch in launches:
        name = _launch_name(launch)
        counts[name] = counts.get(name, 0) + 1
    return counts


def _threads(launch) -> int | str:
    """A recorded launch's thread count ("" for a memset)."""
    bounds = getattr(getattr(launch, "__self__", None), "bounds", None)
    return "" if bounds is None else int(bounds.size)


def _timed(launches, device) -> tuple[dict, list]:
    """Each kernel name's (count, total ms) over the launches run one by one, and each launch's
    (name, threads, ms) in order: Warp's activity timing of the GPU on CUDA, the host's wall time
    per launch on the CPU."""
    seq = []
    if wp.get_device(device).is_cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_MEMSET)
        for launch in launches:
            launch()
        results = wp.timing_end()
        named = len(results) == len(launches)  # one result a launch, in order: named by the launch
        for k, r in enumerate(results):
            name = _launch_name(launches[k]) if named else r.name.removeprefix("forward kernel ")
            seq.append((name, _threads(launches[k]) if named else "", r.elapsed))
    else:
        for launch in launches:
            t = time.perf_counter()
            launch()
            seq.append((_launch_name(launch), _threads(launch), 1e3 * (time.perf_counter() - t)))
    out: dict = {}
    for name, _, ms in seq:
        c, t = out.get(name, (0, 0.0))
        out[name] = (c + 1, t + ms)
    return out, seq


def _sequence(title: str, seq: list) -> None:
    print(f"\n{title}\n")
    print("| # | kernel | threads | time [us] |")
    print("| --- | --- | --- | --- |")
    for k, (name, threads, ms) in enumerate(seq):
        print(f"| {k} | {name} | {threads} | {1e3 * ms:.1f} |")


def _graph_ms(launches, device, reset, repeats: int = 5) -> float:
    """Median time of ``launches`` as one captured graph [ms] (CUDA events around each launch of it;
    ``reset()`` before each, outside the events); nan on the CPU."""
    if not wp.get_device(device).is_cuda:
        return float("nan")
    with wp.ScopedCapture(device=device, force_module_load=False) as capture:
        for launch in launches:
            launch()
    times = []
    for _ in range(repeats):
        reset()
        start, end = wp.Event(device, enable_timing=True), wp.Event(device, enable_timing=True)
        wp.record_event(start)
        wp.capture_launch(capture.graph)
        wp.record_event(end)
        wp.synchronize_device(device)
        times.append(wp.get_event_elapsed_time(start, end))
    return float(np.median(times))


def _table(title: str, timed: dict, counts: dict) -> None:
    print(f"\n{title}\n")
    print("| kernel | launches | time [us] (GPU on CUDA, host wall on the CPU) | per launch [us] |")
    print("| --- | --- | --- | --- |")
    total_n, total_t = 0, 0.0
    for name in sorted(set(counts) | set(timed), key=lambda k: -timed.get(k, (0, 0.0))[1]):
        c, t = timed.get(name, (counts.get(name, 0), float("nan")))
        c = counts.get(name, c)
        total_n += c
        total_t += t if t == t else 0.0
        print(f"| {name} | {c} | {1e3 * t:.1f} | {1e3 * t / max(c, 1):.2f} |")
    print(f"| **total** | **{total_n}** | **{1e3 * total_t:.1f}** | |")


def _cuda_graph_and_step(system, solver, h, vcycle, body, device, reset) -> None:
    """One V-cycle and one CG iteration as captured graphs (CUDA events), then one whole step's
    activity by Warp's timing (TIMING_ALL: kernels, copies, memsets, the CG loop's graph)."""
    gv = _graph_ms(vcycle, device, reset)
    gi = _graph_ms(body, device, reset)
    print(f"\nas one captured graph: V-cycle {1e3 * gv:.1f} us, CG iteration {1e3 * gi:.1f} us")
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    system.run(solver, h, 1)
    results = wp.timing_end()
    its = solver.last_iterations
    step: dict = {}
    for r in results:
        name = re.sub(r"_[0-9a-f]{7,}$", "", r.name.removeprefix("forward kernel ")).split("__locals__")[-1]
        c, t = step.get(name, (0, 0.0))
        step[name] = (c + 1, t + r.elapsed)
    _table(f"one whole step ({its} CG iterations; the CG loop is one graph's entry)", step,
           {k: v[0] for k, v in step.items()})


def profile(size: int, omega_dt: float, device: str, max_iter: int, warmup: int, near_null: str) -> None:
    """One multigrid step's pieces at ``size`` (see the module docstring), printed as tables."""
    from particledyn.solvers import multigrid as mgmod

    system = get_scene("hanging-cloth").builder(size=size).build(device=device)
    h = omega_dt / system.omega_max()
    solver = pd.ImplicitEuler(preconditioner="multigrid", max_iter=max_iter)
    saved = dict(mgmod.OPTIONS)
    mgmod.OPTIONS["near_null"] = near_null
    try:
        t0 = time.perf_counter()
        system.run(solver, h, 1)
        wp.synchronize_device(device)
        first = time.perf_counter() - t0
        iterations = [solver.last_iterations]
        for _ in range(max(0, warmup - 1)):
            system.run(solver, h, 1)
            iterations.append(solver.last_iterations)
        wp.synchronize_device(device)
        mg, pcg = solver._mg, solver._work[2]
        _, vcycle, first_direction, _, body = solver._mg_loop
        print(f"## hanging-cloth {size} x {size}, omega_max dt {omega_dt:g} (dt {h:.3g} s), near_null "
              f"{near_null} ({'rigid' if mg.rigid else 'translations'}), {system.precision.name}, device {device} "
              f"({wp.get_device(device).name})\n")
        print(f"first step {first:.2f} s (set-up {mg.setup_seconds:.2f} s); CG iterations of the {len(iterations)} "
              f"warm-up steps: {iterations}; refresh {1e3 * mg.refresh_seconds:.1f} ms (host wall)\n")
        print("| level | rows | unknowns a node | blocks of A | blocks of P | sweeps |")
        print("| --- | --- | --- | --- | --- | --- |")
        for l, level in enumerate(mg.levels):
            last = l == len(mg.levels) - 1
            dense = f" (dense inverse: {level.n ** 2})" if last else ""
            print(f"| {l} | {level.n} | {level.bs} | {level.A.nnz}{dense} | {'' if level.P is None else level.P.nnz} | "
                  f"{'' if last else mg.level_sweeps(l)} |")
        print(f"\nlaunches (graph nodes): V-cycle {len(vcycle)}, CG iteration {len(body)} "
              f"(at ~3 us a node on an H100: a floor of ~{3 * len(body)} us an iteration from the launches alone)")

        def reset():  # the CG's state at its start: init, z = B r, p = z, start (flags RUNNING)
            pcg.init_launch()
            for launch in vcycle:
                launch()
            first_direction()
            pcg.start_launch()()

        reset()
        by_kernel, seq = _timed(vcycle, device)
        _table("one V-cycle, launch by launch, by kernel", by_kernel, _counts(vcycle))
        _sequence("one V-cycle, launch by launch, in order (threads: the level's rows, or blocks of P)", seq)
        reset()
        _table("one CG iteration (the V-cycle's kernels included), launch by launch, by kernel",
               _timed(body, device)[0], _counts(body))
        if wp.get_device(device).is_cuda:
            try:
                _cuda_graph_and_step(system, solver, h, vcycle, body, device, reset)
            except Exception as e:  # (a profile's later parts still print)
                print(f"\ngraph / whole-step timing failed: {type(e).__name__}: {e}")
    finally:
        mgmod.OPTIONS.clear()
        mgmod.OPTIONS.update(saved)


def main_motion(args) -> None:
    print(f"hanging-cloth from rest, the first {args.seconds:g} s (at most {args.max_steps} steps), float32, "
          f"refresh every {args.refresh_every} step(s), device {args.device} ({wp.get_device(args.device).name})\n")
    print("| size | omega_max dt | dt [s] | preconditioner | steps (simulated s) | CG iterations mean / max / last | "
          "per step [ms] | levels (unknowns a node) | set-up [s] | refresh [ms] | refresh floor [MB, M products, "
          "launches] | CG iteration floor [MB, launches] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for size in args.sizes:
        for odt in [*args.omega_dt, None]:
            for pc in args.preconditioners:
                r = motion(size, odt, pc, args.seconds, args.max_steps, args.device, args.max_iter, args.refresh_every)
                head = f"| {size} | {r['omega_dt']:.0f} | {r['dt']:.3g} | {pc} | {r['steps']} ({r['seconds']:.2f}) |"
                if "failed" in r:
                    print(f"{head} did not converge at {r['failed']} | | | | | | |", flush=True)
                    continue
                mg = (f" {r['levels']} ({'/'.join(map(str, r['bs']))}) | {r['setup']:.2f} | {1e3 * r['refresh']:.1f} | "
                      f"{r['rfloor'][0] / 1e6:.1f}, {r['rfloor'][1] / 1e6:.1f}, {r['rfloor'][2]} | "
                      f"{r['iteration'][0] / 1e6:.1f}, {r['iteration'][1]} |" if "levels" in r else " | | | | |")
                print(f"{head} {r['mean']:.1f} / {r['max']} / {r['last']} | {1e3 * r['step']:.2f} |{mg}", flush=True)
                if args.trace:
                    print(f"  CG iterations by step: {' '.join(map(str, r['trace']))}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256, 512, 1024, 2048])
    ap.add_argument("--omega-dt", type=float, nargs="*", default=[20.0, 200.0, 2000.0],
                    help="omega_max dt values (and always one step per frame; none: only that)")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--max-iter", type=int, default=2000)
    ap.add_argument("--preconditioners", nargs="+", default=["jacobi", "multigrid"])
    ap.add_argument("--motion", action="store_true",
                    help="the real motion from rest: iterations mean / max over the first --seconds of it")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated time of --motion [s]")
    ap.add_argument("--max-steps", type=int, default=240, help="most steps of one --motion row")
    ap.add_argument("--trace", action="store_true", help="--motion: print every step's CG iterations too")
    ap.add_argument("--refresh-every", type=int, default=1, help="steps between the multigrid's refreshes")
    ap.add_argument("--near-null", choices=["rigid", "translations", "auto"], default="auto",
                    help="the multigrid's near-null space")
    ap.add_argument("--profile", action="store_true",
                    help="one multigrid step's pieces per size: levels, launches and GPU time by kernel")
    ap.add_argument("--warmup", type=int, default=3, help="steps before --profile's timings")
    ap.add_argument("--mg", nargs="*", default=[], metavar="KEY=VALUE",
                    help="the multigrid's options (particledyn.solvers.multigrid.OPTIONS), e.g. max_sweeps=1 "
                         "coarse_precision=float64")
    args = ap.parse_args()
    pd.init_warp() if hasattr(pd, "init_warp") else wp.init()
    from particledyn.solvers import multigrid as mgmod

    mgmod.OPTIONS["near_null"] = args.near_null
    for item in args.mg:
        key, _, value = item.partition("=")
        mgmod.OPTIONS[key] = type(mgmod.OPTIONS[key])(value) if key in mgmod.OPTIONS else value
    print(f"multigrid options: {mgmod.OPTIONS}\n")
    if args.profile:
        for size in args.sizes:
            profile(size, args.omega_dt[0] if len(args.omega_dt) == 1 else 200.0, args.device, args.max_iter,
                    args.warmup, args.near_null)
        return
    if args.motion:
        main_motion(args)
        return
    print(f"hanging-cloth, float32, {args.steps} steps after one, device {args.device} "
          f"({wp.get_device(args.device).name})\n")
    print("| size | omega_max dt | dt [s] | preconditioner | CG iterations mean / max | per step [ms] | levels | "
          "set-up [s] | refresh [ms] | hierarchy [MiB] | V-cycle floor [MB, launches] | "
          "CG iteration floor [MB, launches] (finest level assembled) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for size in args.sizes:
        for odt in [*args.omega_dt, None]:
            for pc in args.preconditioners:
                r = run(size, odt, pc, args.steps, args.device, args.max_iter)
                head = f"| {size} | {r['omega_dt']:.0f} | {r['dt']:.3g} | {pc} |"
                if "failed" in r:
                    print(f"{head} did not converge: {r['failed']} | | | | | | | |", flush=True)
                    continue
                mg = (f" {r['levels']} | {r['setup']:.2f} | {1e3 * r['refresh']:.1f} | {r['mib']:.1f} | "
                      f"{r['floor'][0] / 1e6:.1f}, {r['floor'][1]} | {r['iteration'][0] / 1e6:.1f}, {r['iteration'][1]} "
                      f"({r['assembled'][0] / 1e6:.1f}) |") if "levels" in r else " | | | | | |"
                print(f"{head} {r['mean']:.1f} / {r['max']} | {1e3 * r['step']:.2f} |{mg}", flush=True)


if __name__ == "__main__":
    main()
