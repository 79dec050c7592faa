"""Work-precision: error against run time (and against evaluations) for every solver, with SciPy.

The method of ``shared/notes/numerics.md`` (SciML's DiffEqDevTools, Hairer-Norsett-Wanner):

- Problems (:mod:`.problems`): a damped spring and a projectile with drag against their closed
  forms; a non-stiff and a stiff cloth against a float64 DOP853 reference at rtol 1e-12, whose own
  error is measured (against DOP853 at rtol 1e-13, and SciPy's DOP853 on the NumPy right-hand
  side where SciPy is installed); errors within 10x of that are not claimed.
- Error: RMS particle distance to the reference divided by the problem's length scale, at the
  final time (``error``) and the largest over the saved times (``max_error``).
- Sweeps: every solver at fixed steps dt0 / 2^(j/q), q ~ order / 2 (RK45 and DOP853 with
  ``adaptive=False``), and
  RK45 and DOP853 over tolerances (rtol = atol / scale); both precisions; SciPy's RK45 and
  DOP853 (Radau and BDF on stiff problems, with the Jacobian's sparsity) in float64.
- Time: compilation excluded (a warm-up run first), median of up to ``--repeats`` runs, every run
  capped at ``--max-run-seconds`` (then listed as a timeout, as diverged runs are listed as
  diverged); evaluations of the right-hand side counted.
- Fitted orders: the slope of log(error) against log(dt) at fixed steps, over the three smallest
  dt whose error lies between 100x the floor (the reference's error, or eps) and 0.1; a sweep
  stops once its error reaches that floor or 1e-10.
- The answer: for each error level 1e-3 .. 1e-9, the time each solver needs to reach it
  (interpolated in log-log along its curve) and which one is fastest.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
import warp as wp

from ..errors import InstabilityError
from ..solvers import SOLVERS, make_solver
from . import scipy_peer
from .common import device_name
from .problems import problems as make_problems

__all__ = ["work_precision", "write_outputs", "print_summary", "fit_order", "time_to_reach", "LEVELS"]

#: The error levels of the summary.
LEVELS = [10.0**-k for k in range(3, 10)]
#: Theory orders.
ORDERS = {name: cls.order for name, cls in SOLVERS.items()}
ADAPTIVE = ("rk45", "dop853")


class _Timeout(Exception):
    pass


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _errors(positions: np.ndarray, reference: np.ndarray, scale: float) -> np.ndarray:
    """RMS particle distance / scale at each saved time, shape [saves]."""
    d = np.sum((positions - reference) ** 2, axis=2)
    return np.sqrt(np.mean(d, axis=1)) / scale


def _simulate(problem, builder, device, precision, make, dt, per_save, max_seconds) -> dict:
    """One timed run: ``per_save`` steps of ``dt`` between saves, through ``system.run``."""
    system = builder.build(device=device, precision=precision)
    system.watchdog_every = per_save  # the finiteness check at every save (and at the end)
    system.check_stability = False    # measured: a dt beyond the stability estimate runs (and may diverge)
    system.blowup_limit = 1e6 * max(problem.scale, 1.0)
    solver = make()
    n = system.particle_count
    out = np.full((problem.saves, n, 3), np.nan)
    chunks = math.ceil(per_save / 256)
    chunk = per_save // chunks
    status = "ok"
    wp.synchronize_device(system.device)
    cpu = time.process_time()
    start = time.perf_counter()
    try:
        for k in range(problem.saves):
            done = 0
            while done < per_save:
                steps = min(chunk, per_save - done)
                system.run(solver, dt, steps)
                done += steps
                if time.perf_counter() - start > max_seconds and (done < per_save or k < problem.saves - 1):
                    raise _Timeout
            out[k] = system.positions()
        system.check_finite()
    except InstabilityError as e:
        status = "diverged: " + str(e).split(";")[0]
    except _Timeout:
        status = "timeout"
    wp.synchronize_device(system.device)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu
    if status == "ok" and not np.isfinite(out).all():
        status = "diverged: non-finite positions"
    return dict(positions=out, wall_s=wall, cpu_s=cpu, evals=system.eval_count, status=status,
                steps=getattr(solver, "accepted_steps", system.step_count),
                rejected=getattr(solver, "rejected_steps", 0),
                cg_iterations=getattr(solver, "total_iterations", None))


def _timed(problem, builder, device, precision, make, dt, per_save, opts) -> dict:
    """A run repeated while cheap (median wall time); the first run's counts."""
    first = _simulate(problem, builder, device, precision, make, dt, per_save, opts["max_seconds"])
    runs = [first]
    while (first["status"] == "ok" and len(runs) < opts["repeats"]
           and sum(r["wall_s"] for r in runs) + runs[-1]["wall_s"] < opts["repeat_budget"]):
        runs.append(_simulate(problem, builder, device, precision, make, dt, per_save, math.inf))
    first["wall_s"] = statistics.median(r["wall_s"] for r in runs)
    first["cpu_s"] = statistics.median(r["cpu_s"] for r in runs)
    first["runs"] = len(runs)
    return first


def _warm_up(builder, device, precision, make, dt) -> None:
    """Compiles (or loads) the kernels of a solver on a throwaway system."""
    system = builder.build(device=device, precision=precision)
    system.check_stability = False
    solver = make()
    system.run(solver, dt, 2)
    system.check_finite()
    system.positions()


def _reference(problem, builder, device, opts, log) -> dict:
    """Positions at the saved times: the closed form, or float64 DOP853 checked twice."""
    times = problem.save_times()
    if problem.exact is not None:
        return dict(positions=np.stack([problem.exact(t) for t in times]), kind="closed form", floor=0.0,
                    checks={})
    rtol = opts["reference_rtol"]
    outer = problem.duration / problem.saves

    def dop(r):
        return _simulate(problem, builder, device, "float64",
                         lambda: make_solver("dop853", rtol=r, atol=r * problem.scale), outer, 1, math.inf)

    t0 = time.perf_counter()
    ref = dop(rtol)
    log(f"  reference: DOP853 float64 rtol {rtol:g}: {ref['steps']} steps, {time.perf_counter() - t0:.1f} s")
    tight = dop(rtol / 10)
    checks = {f"dop853 rtol {rtol / 10:g} (max over saves)":
              float(_errors(tight["positions"], ref["positions"], problem.scale).max())}
    if opts["peers"]:
        system = builder.build(precision="float64")
        peer = scipy_peer.run_peer("DOP853", system, system.get_state().numpy(), times, rtol=rtol,
                                   atol=rtol * problem.scale, max_seconds=opts["reference_seconds"])
        if peer["status"] == "ok":
            e = _errors(peer["positions"], ref["positions"], problem.scale)
            checks[f"scipy DOP853 rtol {rtol:g} (final)"] = float(e[-1])
        else:
            checks[f"scipy DOP853 rtol {rtol:g}"] = peer["status"]
    floor = max([v for v in checks.values() if isinstance(v, float)] + [0.0])
    log("  reference check: " + ", ".join(f"{k} {v:.2g}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in checks.items()))
    return dict(positions=ref["positions"], kind=f"DOP853 float64 rtol {rtol:g}", floor=floor, checks=checks,
                steps=ref["steps"])


def _row(problem, precision, impl, solver, mode, **kw) -> dict:
    row = dict(problem=problem.name, precision=precision, impl=impl, solver=solver, mode=mode, dt=None, rtol=None,
               atol=None, status="", error=math.nan, max_error=math.nan, wall_s=math.nan, cpu_s=math.nan, runs=0,
               evals=None, steps=None, rejected=None, cg_iterations=None, jac_evals=None, lu=None, at_floor=False)
    row.update(kw)
    return row


def _finish(row, result, ref, problem) -> dict:
    row.update(status=result["status"], wall_s=result["wall_s"], cpu_s=result.get("cpu_s", math.nan),
               runs=result.get("runs", 1), evals=result["evals"],
               steps=result.get("steps"), rejected=result.get("rejected"),
               cg_iterations=result.get("cg_iterations"), jac_evals=result.get("jac_evals"), lu=result.get("lu"))
    if result["status"] == "ok":
        e = _errors(result["positions"], ref["positions"], problem.scale)
        row.update(error=float(e[-1]), max_error=float(e.max()), at_floor=bool(e[-1] < 10 * ref["floor"]))
    return row


def _label(row) -> str:
    if row["impl"] == "scipy":
        return f"scipy {row['solver']}"
    tag = {"float64": "f64", "float32": "f32"}[row["precision"]]
    return f"{row['solver']} {tag}" + (" (tol)" if row["mode"] == "tolerance" else "")


def _costs_per_eval(builder, device, precision, clock, count=50) -> tuple[float, float]:
    """Median seconds (``clock``: time.perf_counter or time.process_time) of one deriv_eval and of one
    system.derivative (the fused one the solvers use) of the problem's initial state."""
    system = builder.build(device=device, precision=precision)
    y = system.get_state()
    out = wp.empty_like(y)
    costs = []
    for evaluate in (system.deriv_eval, system.derivative):
        evaluate(y, 0.0, out=out)
        wp.synchronize_device(system.device)
        times = []
        for _ in range(5):
            t0 = clock()
            for _ in range(count):
                evaluate(y, 0.0, out=out)
            wp.synchronize_device(system.device)
            times.append((clock() - t0) / count)
        costs.append(statistics.median(times))
    return costs[0], costs[1]


def _eval_costs(builder, device, precisions, clock) -> dict:
    """``deriv_eval_s`` and ``derivative_s``: per precision, the seconds of one evaluation."""
    costs = {p: _costs_per_eval(builder, device, p, clock) for p in precisions}
    return dict(deriv_eval_s={p: c[0] for p, c in costs.items()}, derivative_s={p: c[1] for p, c in costs.items()})


def _numpy_cost_per_eval(builder, clock, count=50) -> float:
    from .numpy_rhs import NumpyRHS

    system = builder.build(precision="float64")
    rhs, y = NumpyRHS(system), system.get_state().numpy()
    times = []
    for _ in range(5):
        t0 = clock()
        for _ in range(count):
            rhs(0.0, y)
        times.append((clock() - t0) / count)
    return statistics.median(times)


def _options(args) -> dict:
    quick = bool(getattr(args, "quick", False))
    peers = not getattr(args, "no_peer", False) and scipy_peer.available()
    levels = args.levels if args.levels is not None else (6 if quick else 12)
    tolerances = args.tolerances or ([1e-3, 1e-5, 1e-7, 1e-9] if quick else [10.0**-k for k in range(2, 11)])
    max_seconds = args.max_run_seconds if args.max_run_seconds is not None else (0.5 if quick else 20.0)
    return dict(quick=quick, peers=peers, levels=levels, tolerances=sorted(tolerances, reverse=True),
                max_seconds=max_seconds, repeats=args.repeats if args.repeats is not None else (1 if quick else 5),
                repeat_budget=0.5 if quick else 3.0, reference_rtol=1e-10 if quick else 1e-12,
                reference_seconds=30.0 if quick else 600.0)


def work_precision(args, log=_log) -> dict:
    """Runs the study. Returns a dict: ``meta``, ``problems`` (per problem: reference, costs),
    ``runs`` (one row per run, diverged and timed-out ones included), ``summary`` (per problem
    and error level: the time each solver needs), ``orders`` (fitted orders)."""
    opts = _options(args)
    device = args.device
    precisions = ["float32", "float64"] if args.precision in (None, "both") else [args.precision]
    solvers = args.solvers or list(SOLVERS)
    chosen = make_problems(args.problems, quick=opts["quick"], size=args.size, duration=args.duration,
                           stiffness=args.stiffness)
    meta = dict(device=device_name(device), machine=_machine(), warp=wp.config.version, numpy=np.__version__,
                scipy=scipy_peer.scipy_version(), peers=opts["peers"], quick=opts["quick"],
                max_run_seconds=opts["max_seconds"], repeats=opts["repeats"], levels=opts["levels"],
                tolerances=opts["tolerances"], date=time.strftime("%Y-%m-%d %H:%M"),
                clock="cpu_s" if getattr(args, "clock", "wall") == "cpu" else "wall_s")
    if not opts["peers"]:
        log("SciPy is not installed: the SciPy peers are skipped (pip install 'particledyn[compare]')"
            if not scipy_peer.available() else "SciPy peers skipped (--no-peer)")
    runs, info = [], {}
    clock = time.process_time if meta["clock"] == "cpu_s" else time.perf_counter
    for problem in chosen:
        builder = problem.build()
        log(f"{problem.name}: {problem.title}, T = {problem.duration:g} s")
        ref = _reference(problem, builder, device, opts, log)
        info[problem.name] = dict(title=problem.title, duration=problem.duration, saves=problem.saves,
                                  scale=problem.scale, params=problem.params, reference=ref["kind"],
                                  reference_floor=ref["floor"], reference_checks=ref["checks"],
                                  **_eval_costs(builder, device, precisions, clock),
                                  numpy_rhs_s=_numpy_cost_per_eval(builder, clock))
        for precision in precisions:
            for name in solvers:
                runs += _fixed_sweep(problem, builder, device, precision, name, ref, opts, log)
                if name in ADAPTIVE:
                    runs += _tolerance_sweep(problem, builder, device, precision, name, ref, opts, log)
        if opts["peers"]:
            methods = scipy_peer.PEER_METHODS["all"] + (scipy_peer.PEER_METHODS["stiff"] if problem.stiff else [])
            for method in methods:
                runs += _peer_sweep(problem, builder, method, ref, opts, log)
    study = dict(meta=meta, problems=info, runs=runs)
    study["summary"] = _summary(study)
    study["orders"] = _orders(study)
    return study


def _machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} logical cores, {platform.system()}"


def _floor(ref, precision) -> float:
    """The smallest error worth resolving: 100x the reference's own error or the precision's eps."""
    return 100.0 * max(ref["floor"], float(np.finfo(precision).eps))


def _fixed_sweep(problem, builder, device, precision, name, ref, opts, log) -> list[dict]:
    """dt0 / 2^(j/q) for j < levels (q = order / 2 rounded, at least 1: the error falls ~4x per
    level for every order), until the error reaches the floor (or 1e-10, past the last level) or
    a run would pass the cap."""
    rows = []
    interval = problem.duration / problem.saves
    options = {"adaptive": False} if name in ADAPTIVE else {}
    q = max(1, round(ORDERS[name] / 2))
    base = int(round(interval / problem.dt0))

    def make():
        return make_solver(name, **options)

    _warm_up(builder, device, precision, make, problem.dt0)
    predicted, last = 0.0, 0
    for j in range(opts["levels"]):
        per_save = max(last + 1, int(round(base * 2.0 ** (j / q))))
        last = per_save
        dt = interval / per_save
        row = _row(problem, precision, "particledyn", name, "fixed dt", dt=dt)
        if predicted > opts["max_seconds"]:
            row.update(status=f"timeout (not run: predicted {predicted:.3g} s > {opts['max_seconds']:g} s; "
                       "smaller dt not run)")
            rows.append(row)
            break
        result = _timed(problem, builder, device, precision, make, dt, per_save, opts)
        rows.append(_finish(row, result, ref, problem))
        _progress(log, row)
        if row["status"] == "ok":
            predicted = 2.0 ** (1.0 / q) * row["wall_s"]
            if row["error"] < max(_floor(ref, precision), 0.1 * LEVELS[-1]):
                break  # at the error floor (smaller steps only measure rounding) or past the last level
        elif row["status"] == "timeout":
            break
    return rows


def _tolerance_sweep(problem, builder, device, precision, name, ref, opts, log) -> list[dict]:
    rows = []
    interval = problem.duration / problem.saves
    last_wall = 0.0
    # float32 resolves no rtol below 100 eps (the solvers refuse it): its sweep ends at 2e-5
    tolerances = sorted({max(r, 2e-5) if precision == "float32" else r for r in opts["tolerances"]}, reverse=True)
    for rtol in tolerances:
        atol = rtol * problem.scale
        row = _row(problem, precision, "particledyn", name, "tolerance", rtol=rtol, atol=atol)
        if rtol < 100 * float(np.finfo(precision).eps):
            row.update(status=f"refused (rtol below 100 eps of {precision}, which the solvers refuse)")
            rows.append(row)
            continue
        if last_wall * 1.5 > opts["max_seconds"]:
            row.update(status=f"timeout (not run: predicted > {opts['max_seconds']:g} s)")
            rows.append(row)
            continue

        def make(rtol=rtol, atol=atol):
            return make_solver(name, rtol=rtol, atol=atol)

        if not last_wall:
            _warm_up(builder, device, precision, make, interval)
        result = _timed(problem, builder, device, precision, make, interval, 1, opts)
        rows.append(_finish(row, result, ref, problem))
        _progress(log, row)
        last_wall = row["wall_s"] if row["status"] == "ok" else (math.inf if row["status"] == "timeout" else last_wall)
    return rows


def _peer_sweep(problem, builder, method, ref, opts, log) -> list[dict]:
    rows = []
    system = builder.build(precision="float64")
    y0 = system.get_state().numpy()
    last_wall = 0.0
    for rtol in opts["tolerances"]:
        atol = rtol * problem.scale
        row = _row(problem, "float64", "scipy", method, "tolerance", rtol=rtol, atol=atol)
        if rtol < 100 * float(np.finfo(np.float64).eps):
            row.update(status="refused (rtol below 100 eps, which SciPy raises to 100 eps)")
            rows.append(row)
            continue
        if last_wall * 1.5 > opts["max_seconds"]:
            row.update(status=f"timeout (not run: predicted > {opts['max_seconds']:g} s)")
            rows.append(row)
            continue
        result = scipy_peer.run_peer(method, system, y0, problem.save_times(), rtol=rtol, atol=atol,
                                     max_seconds=opts["max_seconds"])
        runs = [result]
        while (result["status"] == "ok" and len(runs) < opts["repeats"]
               and sum(r["wall_s"] for r in runs) + runs[-1]["wall_s"] < opts["repeat_budget"]):
            runs.append(scipy_peer.run_peer(method, system, y0, problem.save_times(), rtol=rtol, atol=atol,
                                            max_seconds=math.inf))
        result["wall_s"] = statistics.median(r["wall_s"] for r in runs)
        result["cpu_s"] = statistics.median(r["cpu_s"] for r in runs)
        result["runs"] = len(runs)
        rows.append(_finish(row, result, ref, problem))
        _progress(log, row)
        last_wall = row["wall_s"] if row["status"] == "ok" else math.inf
    return rows


def _progress(log, row) -> None:
    what = f"dt {row['dt']:.3g}" if row["mode"] == "fixed dt" else f"rtol {row['rtol']:.0e}"
    if row["status"] == "ok":
        result = f"error {row['error']:.2e} in {row['wall_s']:.3g} s ({row['evals']} evals)"
    else:
        result = row["status"]
    log(f"  {row['precision']} {_label(row):22s} {what:12s} {result}")


# --- the answer: time to reach each error level, fitted orders --------------------------------


def time_to_reach(points, level: float):
    """Wall time (and evaluations) at which a work-precision curve first reaches ``level``.

    ``points``: (wall_s, error, evals) of the successful runs. Sorted by wall time, the first run
    with error <= level and the one before it are interpolated in log-log (log wall and log evals
    linear in log error); if the cheapest run is already below ``level``, its own cost is an upper
    bound. Returns (wall_s, evals, bounded) or None if the curve never reaches ``level``.
    """
    pts = sorted((w, e, n) for w, e, n in points if w > 0 and e > 0 and math.isfinite(e))
    for i, (w, e, n) in enumerate(pts):
        if e <= level:
            if i == 0:
                return w, n, True
            w0, e0, n0 = pts[i - 1]
            f = (math.log(level) - math.log(e0)) / (math.log(e) - math.log(e0))
            return (math.exp(math.log(w0) + f * (math.log(w) - math.log(w0))),
                    math.exp(math.log(n0) + f * (math.log(n) - math.log(n0))), False)
    return None


def fit_order(x, err, floor: float, count: int = 3):
    """Least-squares slope of log(err) against log(x) over the ``count`` smallest x whose error
    lies in (floor, 0.1] (the asymptotic range: above rounding and the reference's error).

    Returns (slope, points used), slope None with fewer than 2 points.
    """
    sel = sorted((a, e) for a, e in zip(x, err) if a and math.isfinite(e) and floor < e <= 0.1)[:count]
    if len(sel) < 2:
        return None, len(sel)
    a, e = np.log([s[0] for s in sel]), np.log([s[1] for s in sel])
    return float(np.polyfit(a, e, 1)[0]), len(sel)


def _curves(rows, clock="wall_s"):
    curves = {}
    for r in rows:
        if r["status"] == "ok" and not r["at_floor"]:
            curves.setdefault(_label(r), []).append((r[clock], r["error"], r["evals"]))
    return curves


def _summary(study) -> list[dict]:
    out = []
    for name, info in study["problems"].items():
        rows = [r for r in study["runs"] if r["problem"] == name]
        curves = _curves(rows, study["meta"]["clock"])
        for level in LEVELS:
            if level < 10 * info["reference_floor"]:
                continue
            reach = {label: time_to_reach(pts, level) for label, pts in curves.items()}
            reach = {k: v for k, v in reach.items() if v is not None}
            entry = dict(problem=name, level=level)
            for group, pick in (("fastest", lambda k: True), ("ours", lambda k: not k.startswith("scipy")),
                                ("ours_f64", lambda k: " f64" in k), ("scipy", lambda k: k.startswith("scipy"))):
                cands = {k: v for k, v in reach.items() if pick(k)}
                if cands:
                    best = min(cands, key=lambda k: cands[k][0])
                    entry[group] = best
                    entry[group + "_s"] = cands[best][0]
                    entry[group + "_evals"] = cands[best][1]
            dop = reach.get("scipy DOP853")
            if dop is not None:
                entry["scipy_dop853_s"] = dop[0]
                if "ours_f64_s" in entry:
                    entry["ratio_ours_f64_to_scipy_dop853"] = entry["ours_f64_s"] / dop[0]
                # the cost per evaluation (with the solver's share of kernels) now, and the one at which
                # our fastest float64 solver, and our DOP853 (the same steps as SciPy's), would take 1/5
                # of SciPy DOP853's time
                for key, label in (("ours_f64", entry.get("ours_f64")), ("dop853", "dop853 f64 (tol)")):
                    hit = reach.get(label)
                    if hit and hit[1]:
                        entry[key + "_s_per_eval"] = hit[0] / hit[1]
                        entry[key + "_needed_s_per_eval"] = dop[0] / 5.0 / hit[1]
            entry["all"] = {k: v[0] for k, v in sorted(reach.items(), key=lambda kv: kv[1][0])}
            out.append(entry)
    return out


def _orders(study) -> list[dict]:
    out = []
    for name, info in study["problems"].items():
        for precision in ("float64", "float32"):
            floor = _floor(dict(floor=info["reference_floor"]), precision)
            for solver in ORDERS:
                fixed = [r for r in study["runs"] if r["problem"] == name and r["precision"] == precision
                         and r["solver"] == solver and r["impl"] == "particledyn" and r["mode"] == "fixed dt"]
                if not fixed:
                    continue
                ok = [r for r in fixed if r["status"] == "ok"]
                slope, n = fit_order([r["dt"] for r in ok], [r["error"] for r in ok], floor)
                out.append(dict(problem=name, precision=precision, solver=solver, theory=ORDERS[solver],
                                order=slope, points=n,
                                within_0_3=None if slope is None else abs(slope - ORDERS[solver]) <= 0.3))
    return out


# --- output: tables, files, plots ---------------------------------------------------------------


def _g(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def _time(entry, key):
    return f"{entry[key]:.3g} s" if key in entry else "not reached"


def summary_markdown(study) -> str:
    meta = study["meta"]
    lines = ["# particledyn work-precision study", "",
             f"Device: {meta['device']}; machine: {meta['machine']}; Warp {meta['warp']}, NumPy {meta['numpy']}, "
             + (f"SciPy {meta['scipy']}." if meta["peers"] else
                "SciPy not installed: peers skipped (`pip install 'particledyn[compare]'`).")
             + f" {meta['date']}{', --quick' if meta['quick'] else ''}; runs capped at {meta['max_run_seconds']:g} s, "
             f"median of up to {meta['repeats']} runs (those over a few seconds run once); times are "
             + ("process CPU times (--clock cpu)." if meta["clock"] == "cpu_s" else "wall times."), "",
             "Error: RMS particle distance to the reference / the problem's length, at the final time. "
             "Times to reach a level are interpolated in log-log along each solver's curve (f64 / f32: "
             "particledyn in float64 / float32; (tol): the tolerance sweep, else fixed dt; SciPy in float64).", ""]
    for name, info in study["problems"].items():
        lines += [f"## {info['title']}", ""]
        de = ", ".join(f"{p} {v * 1e6:.0f} us" for p, v in info["deriv_eval_s"].items())
        fd = ", ".join(f"{p} {v * 1e6:.0f} us" for p, v in info.get("derivative_s", {}).items())
        lines += [f"T = {info['duration']:g} s, {info['params'].get('particles')} particles. Reference: "
                  f"{info['reference']}" + ("" if not info["reference_checks"] else
                                            " (its own error: " + ", ".join(
                                                f"{k} {_g(v, '.2g')}" if isinstance(v, float) else f"{k} {v}"
                                                for k, v in info["reference_checks"].items()) + ")")
                  + f". One deriv_eval (the reference path): {de}"
                  + (f"; one system.derivative (the fused one the solvers use): {fd}" if fd else "")
                  + f"; the NumPy right-hand side: {info['numpy_rhs_s'] * 1e6:.0f} us.", "",
                  f"![work-precision: {name}](accuracy_{name}.png)", "",
                  "| error | fastest | time | particledyn's fastest | time | SciPy's fastest | time | "
                  "ours (f64) / SciPy DOP853 |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for e in [s for s in study["summary"] if s["problem"] == name]:
            lines.append(f"| {e['level']:.0e} | {e.get('fastest', '-')} | {_time(e, 'fastest_s')} | "
                         f"{e.get('ours', '-')} | {_time(e, 'ours_s')} | {e.get('scipy', '-')} | "
                         f"{_time(e, 'scipy_s')} | {_g(e.get('ratio_ours_f64_to_scipy_dop853'), '.2f')} |")
        ratios = [e["ratio_ours_f64_to_scipy_dop853"] for e in study["summary"]
                  if e["problem"] == name and "ratio_ours_f64_to_scipy_dop853" in e]
        if ratios:
            lines.append(f"\nparticledyn (float64) takes <= 1/5 of SciPy DOP853's time at "
                         f"{sum(r <= 0.2 for r in ratios)} of {len(ratios)} levels (the target of issue 9).")
        floor = info["reference_floor"]
        if floor:
            lines.append(f"\nLevels below 10x the reference's own error ({floor:.1g}) are not claimed.")
        needs = [e for e in study["summary"] if e["problem"] == name and "scipy_dop853_s" in e]
        if needs:
            lines += ["", "Cost per right-hand-side evaluation (time / evaluations, the solver's own kernels "
                      "included): now, and what would give 1/5 of SciPy DOP853's time at the same number of "
                      "evaluations:", "",
                      "| error | SciPy DOP853 | particledyn's fastest (f64) | per evaluation now | needed | "
                      "particledyn DOP853 per evaluation now | needed |", "| --- | --- | --- | --- | --- | --- | --- |"]

            def us(e, key):
                return f"{e[key] * 1e6:.0f} us" if key in e else "-"
            for e in needs:
                lines.append(f"| {e['level']:.0e} | {e['scipy_dop853_s']:.3g} s | {e.get('ours_f64', '-')} | "
                             f"{us(e, 'ours_f64_s_per_eval')} | {us(e, 'ours_f64_needed_s_per_eval')} | "
                             f"{us(e, 'dop853_s_per_eval')} | {us(e, 'dop853_needed_s_per_eval')} |")
        lines += ["", "Fitted orders: the slope of log error against log dt at fixed dt (RK45 and DOP853 with "
                  "adaptive=False), over the 3 smallest dt whose error lies between 100x the floor (the "
                  "reference's error, or eps) and 0.1:", "",
                  "| solver | theory | float64 | float32 |", "| --- | --- | --- | --- |"]
        for solver in ORDERS:
            o = {x["precision"]: x for x in study["orders"] if x["problem"] == name and x["solver"] == solver}
            if not o:
                continue

            def fmt(x):
                if x is None:
                    return "-"
                if x["order"] is None:
                    return f"n/a ({x['points']} point{'s' * (x['points'] != 1)} in range)"
                return f"{x['order']:.2f} ({x['points']} pts)"
            lines.append(f"| {solver} | {ORDERS[solver]} | {fmt(o.get('float64'))} | {fmt(o.get('float32'))} |")
        bad = [r for r in study["runs"] if r["problem"] == name and r["status"] != "ok"]
        if bad:
            lines += ["", "Runs that did not finish (listed, not dropped):", ""]
            for r in bad:
                what = f"dt {r['dt']:.3g}" if r["mode"] == "fixed dt" else f"rtol {r['rtol']:.0e}"
                lines.append(f"- {_label(r)}, {what}: {r['status']}")
        lines.append("")
    return "\n".join(lines)


def print_summary(study) -> None:
    print(summary_markdown(study))


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def output_files(problem_names) -> list[str]:
    """The files ``write_outputs`` writes under --out."""
    return ["accuracy.csv", "accuracy.json", "accuracy.md"] + [f"accuracy_{n}.png" for n in problem_names]


def write_outputs(study, out_dir: str, log=_log) -> list[str]:
    """Writes accuracy.csv (one row per run), accuracy.json (everything), accuracy.md (the tables)
    and one accuracy_<problem>.png per problem (if matplotlib is installed); returns the paths."""
    import csv

    written = []
    path = os.path.join(out_dir, "accuracy.csv")
    keys = list(study["runs"][0]) if study["runs"] else []
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(study["runs"])
    written.append(path)
    path = os.path.join(out_dir, "accuracy.json")
    with open(path, "w") as f:
        json.dump(_jsonable(study), f, indent=1, allow_nan=False)
    written.append(path)
    path = os.path.join(out_dir, "accuracy.md")
    with open(path, "w") as f:
        f.write(summary_markdown(study))
    written.append(path)
    try:
        import matplotlib
    except ImportError:
        log("plots skipped: matplotlib is not installed (pip install 'particledyn[plot]')")
        return written
    matplotlib.use("Agg")
    for name in study["problems"]:
        path = os.path.join(out_dir, f"accuracy_{name}.png")
        plot_problem(study, name, path)
        written.append(path)
    return written


_STYLE = {  # label stem -> (colour, marker): one distinct pair per solver and peer
    "euler": ("#1f77b4", "o"), "midpoint": ("#ff7f0e", "s"), "rk4": ("#2ca02c", "^"),
    "symplectic-euler": ("#d62728", "v"), "verlet": ("#9467bd", "D"), "implicit-euler": ("#8c564b", "P"),
    "rk45": ("#e377c2", "X"), "dop853": ("#17becf", "*"), "rk45 (tol)": ("#bcbd22", "h"),
    "dop853 (tol)": ("#000080", "p"), "scipy RK45": ("#7f7f7f", "<"), "scipy DOP853": ("#000000", ">"),
    "scipy Radau": ("#a05000", "1"), "scipy BDF": ("#505050", "2"),
}


def plot_problem(study, name, path) -> None:
    """log error against log wall time (top) and log evaluations (bottom), float64 with SciPy (left)
    and float32 (right); one line per solver and peer."""
    import matplotlib.pyplot as plt

    info = study["problems"][name]
    rows = [r for r in study["runs"] if r["problem"] == name and r["status"] == "ok" and r["error"] > 0]
    fig, axes = plt.subplots(2, 2, figsize=(13, 10), sharey=True)
    for col, precision in enumerate(("float64", "float32")):
        for label in dict.fromkeys(_label(r) for r in rows):
            sel = [r for r in rows if _label(r) == label and r["precision"] == precision]  # SciPy: float64
            if not sel:
                continue
            stem = label.replace(" f64", "").replace(" f32", "")
            colour, marker = _STYLE.get(stem, ("#333333", "."))
            style = "--" if stem.startswith("scipy") else "-"
            for row_i, key in enumerate((study["meta"]["clock"], "evals")):
                pts = sorted((r[key], r["error"]) for r in sel)
                axes[row_i, col].loglog(*zip(*pts), style, color=colour, marker=marker, label=stem, markersize=6)
        clock = "CPU time [s]" if study["meta"]["clock"] == "cpu_s" else "wall time [s]"
        for row_i, xlabel in enumerate((clock, "right-hand-side evaluations")):
            ax = axes[row_i, col]
            ax.set_xlabel(xlabel)
            ax.grid(True, which="both", alpha=0.3)
            if info["reference_floor"]:
                ax.axhline(10 * info["reference_floor"], color="grey", lw=0.8, ls=":")
            ax.set_title(f"{precision}" + (" (SciPy dashed)" if precision == "float64" else ""))
        if axes[0, col].get_legend_handles_labels()[0]:  # (a precision not run: an empty panel, no legend)
            axes[0, col].legend(fontsize=8, ncol=2, loc="lower left")
    for row_i in range(2):
        axes[row_i, 0].set_ylabel("final RMS position error / length")
    fig.suptitle(f"{info['title']} on {study['meta']['device']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
