"""What recording costs: wall time of a cloth run with and without ``pd.Recorder``.

    python benchmarks/recording_overhead.py                       # 256 x 256 cloth, a frame every 10 steps
    python benchmarks/recording_overhead.py --size 128 --every 1 --frames 60 --device cuda:0

The same system is stepped ``frames * every`` steps through ``system.run`` (the fast path), in
pairs: a plain run, then the same run recorded by one recorder variant, ``--repeats`` pairs per
variant; each recorded run's wall time includes the recorder's ``close()`` (every frame written,
the file's footer). The first table gives the overhead of each pair: of the wall time (median
and range: on a shared machine the load changes between runs), of the CPU time of the thread
that simulates (the work on the critical path; on an idle machine with a core to spare for the
background threads, the wall-time overhead) and of the whole process (all the work), then the
time the caller spent inside ``rec.log()``, the time the logging thread spent (overlapped with
the next steps) and the file size. The second gives what one frame costs the caller's thread, piece by piece (best of
30, the least disturbed), against the steps between frames. The target: <= 25 % for
a 256 x 256 cloth recorded every 10th step on the CPU.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

os.environ.setdefault("RERUN_ANALYTICS", "0")

VARIANTS = {
    "recorded (defaults)": {},
    "color_by=strain": {"color_by": "strain"},
    "color_by=speed": {"color_by": "speed"},
    "energy=False": {"energy": False},
    "shading=None": {"shading": None},
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="cloth particles per side")
    parser.add_argument("--every", type=int, default=10, help="steps between recorded frames")
    parser.add_argument("--frames", type=int, default=30, help="frames recorded per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each variant, interleaved")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--solver", default="verlet")
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help="comma-separated subset of: " + ", ".join(VARIANTS))
    parser.add_argument("--verbose", action="store_true", help="show Warp's messages")
    args = parser.parse_args(argv)
    for what in ("size", "every", "frames", "repeats"):
        if getattr(args, what) < (2 if what == "size" else 1):
            parser.error(f"--{what} must be >= {2 if what == 'size' else 1}")
    chosen = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in chosen if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; choose from {list(VARIANTS)}")

    import warp as wp

    if not args.verbose:
        wp.config.quiet = True
        if hasattr(wp, "LOG_WARNING"):
            wp.config.log_level = wp.LOG_WARNING
    import particledyn as pd
    from particledyn.precision import resolve_device
    from particledyn.scenes import default_dt, get_scene

    try:
        resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"recording_overhead.py: {e}") from None
    scene = get_scene("hanging-cloth")
    system = scene.builder(args.size, 0).build(device=args.device)
    solver = pd.make_solver(args.solver)
    dt = default_dt(scene, system, solver)
    steps = args.frames * args.every
    springs = sum(len(f.segments()) for f in system.forces if isinstance(f, pd.Springs))
    print(f"hanging-cloth {args.size} x {args.size}: {system.particle_count:,} particles, {springs:,} springs, "
          f"{args.solver}, dt = {dt:.3g} s, {system.device}; {args.frames} frames x {args.every} steps "
          f"per run, {args.repeats} pairs per variant", flush=True)

    tmp = tempfile.mkdtemp(prefix="particledyn-bench-")
    # warm up: kernels compiled or loaded, the recorder's code paths run once
    system.run(solver, dt, 2)
    pd.record(system, solver, dt, 2, os.path.join(tmp, "warmup.rrd"), every=1, body="cloth", color_by="strain",
              overwrite=True)
    pd.record(system, solver, dt, 2, os.path.join(tmp, "warmup.rrd"), every=1, body="cloth", color_by="speed",
              overwrite=True)
    wp.synchronize_device(system.device)

    def clocks() -> tuple[float, float, float]:
        """Wall time, this (the simulating) thread's CPU time and the whole process's CPU time [s]."""
        return time.perf_counter(), time.thread_time(), time.process_time()

    def elapsed(t0) -> dict:
        t1 = clocks()
        return {"wall": t1[0] - t0[0], "main_cpu": t1[1] - t0[1], "cpu": t1[2] - t0[2]}

    def plain() -> dict:
        t0 = clocks()
        for _ in range(args.frames):
            system.run(solver, dt, args.every)
        wp.synchronize_device(system.device)
        return elapsed(t0)

    def recorded(options) -> dict:
        path = os.path.join(tmp, "run.rrd")
        t0 = clocks()
        with pd.Recorder(path, system, body="cloth", overwrite=True, **options) as rec:
            for _ in range(args.frames):
                system.run(solver, dt, args.every)
                rec.log()
        return elapsed(t0) | {"log": rec.log_seconds, "background": rec.background_seconds,
                              "mb": os.path.getsize(path) / 1e6}

    # pairs: each recorded run right after a plain run of its own, so that a change in the machine's
    # load between runs cancels out of the ratio
    pairs = {v: [] for v in chosen}
    for r in range(args.repeats):
        for v in chosen:
            base = plain()
            pairs[v].append((base, recorded(VARIANTS[v])))
        print(f"  repeat {r + 1}/{args.repeats} done", file=sys.stderr, flush=True)

    frames = args.frames + 1

    def overhead(v, key):
        return statistics.median(100 * (rec[key] / base[key] - 1) for base, rec in pairs[v])

    print()
    print(f"| {'run':<22} | wall: median | wall: range | simulating thread CPU | process CPU | plain [s] | "
          f"in log() [ms/frame] | logging thread [ms/frame] | file [MB] |")
    print(f"| {'-' * 22} | -----------: | ----------: | --------------------: | ----------: | --------: | "
          f"------------------: | ------------------------: | --------: |")
    for v in chosen:
        ratios = [100 * (rec["wall"] / base["wall"] - 1) for base, rec in pairs[v]]
        plain_s = statistics.median(base["wall"] for base, _ in pairs[v])
        log_ms = 1e3 * statistics.median(rec["log"] for _, rec in pairs[v]) / frames
        bg_ms = 1e3 * statistics.median(rec["background"] for _, rec in pairs[v]) / frames
        spread = f"{min(ratios):+.0f} .. {max(ratios):+.0f}%"
        print(f"| {v:<22} | {statistics.median(ratios):+11.1f}% | {spread:>11} | {overhead(v, 'main_cpu'):+20.1f}% | "
              f"{overhead(v, 'cpu'):+10.1f}% | {plain_s:9.3f} | {log_ms:19.2f} | {bg_ms:25.2f} | "
              f"{pairs[v][-1][1]['mb']:9.1f} |")
    print(f"\n{steps:,} steps per run; overhead = recorded / plain - 1, median over {args.repeats} adjacent pairs: of "
          f"the wall time, of the CPU time of the thread that simulates (the critical path's work), and of the\n"
          f"whole process's CPU time (the simulation, the logging thread, Rerun's encoder and the file writer)")

    # what one frame costs the caller's thread, piece by piece (best of 30: the least disturbed)
    pieces = {"one step (system.run)": lambda: system.run(solver, dt, 1),
              "energies (kinetic + potential)": lambda: (system.kinetic_energy(), system.potential_energy())}
    open_recorders = []
    for v in chosen:
        rec = pd.Recorder(os.path.join(tmp, "pieces.rrd"), system, body="cloth", overwrite=True,
                          **(VARIANTS[v] | {"energy": False}))
        open_recorders.append(rec)
        # the part of log() after the energies, in the caller (on the CPU after the first frame: copying
        # x and v for the logging thread), and all of the frame's drawing and copies wherever they run
        pieces[f"caller's take(): {v}"] = (lambda r: lambda: r._copies.release(r._copies.take(system)))(rec)
        pieces[f"drawing + copies: {v}"] = (lambda r: lambda: r._copies.wait(r._copies.take(system)))(rec)
    best = {name: float("inf") for name in pieces}
    for _ in range(30):
        for name, fn in pieces.items():
            t0 = time.perf_counter()
            fn()
            wp.synchronize_device(system.device)
            best[name] = min(best[name], time.perf_counter() - t0)
    for rec in open_recorders:
        rec.close()
    step = best["one step (system.run)"]
    print(f"\n| per frame, piece by piece (best of 30)        | {'[ms]':>7} | per {args.every} steps |")
    print(f"| {'-' * 46} | ------: | ------------: |")
    for name, t in best.items():
        share = "" if name.startswith("one step") else f"{100 * t / (args.every * step):+12.1f}%"
        print(f"| {name:<46} | {1e3 * t:7.2f} | {share:>13} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
