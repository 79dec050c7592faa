"""The sweeps of the work-precision study: timed runs against a reference, at fixed steps,
over tolerances and for the SciPy peers; each run one row."""

from __future__ import annotations

import math
import statistics
import sys
import time

import numpy as np
import warp as wp

from ...errors import InstabilityError
from ...solvers import SOLVERS, make_solver
from .. import scipy_peer

#: The error levels of the summary.
LEVELS = [10.0**-k for k in range(3, 10)]
#: Sweep names that are a solver with options: name -> (CLI solver name, options).
VARIANTS = {"implicit-euler:jacobi": ("implicit-euler", {"preconditioner": "jacobi"}),
            "implicit-euler:multigrid": ("implicit-euler", {"preconditioner": "multigrid"}),
            "bdf2:jacobi": ("bdf2", {"preconditioner": "jacobi"}),
            "bdf2:multigrid": ("bdf2", {"preconditioner": "multigrid"})}
#: Theory orders (by sweep name).
ORDERS = {name: cls.order for name, cls in SOLVERS.items()}
ORDERS.update({name: SOLVERS[base].order for name, (base, _) in VARIANTS.items()})


def _maker(name: str, **options):
    """A function making the solver of sweep name ``name`` (a CLI name or a :data:`VARIANTS` one)."""
    base, own = VARIANTS.get(name, (name, {}))

    def make():
        return make_solver(base, **own, **options)
    return make
ADAPTIVE = ("rk45", "dop853")


class _Timeout(Exception):
    pass


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _errors(positions: np.ndarray, reference: np.ndarray, scale: float) -> np.ndarray:
    """RMS particle distance / scale at each saved time, shape [saves]."""
    d = np.sum((positions - reference) ** 2, axis=2)
    return np.sqrt(np.mean(d, axis=1)) / scale


def _simulate(problem, builder, device, precision, make, dt, per_save, max_seconds, time_first=False) -> dict:
    """One timed run: ``per_save`` steps of ``dt`` between saves, through ``system.run``.

    ``time_first``: the first step runs alone and ``setup_s`` says how much longer it took than the
    mean of the others (a set-up the solver does at its first step, e.g. a multigrid hierarchy)."""
    system = builder.build(device=device, precision=precision)
    system.watchdog_every = per_save  # the finiteness check at every save (and at the end)
    system.check_stability = False    # measured: a dt beyond the stability estimate runs (and may diverge)
    system.blowup_limit = 1e6 * max(problem.scale, 1.0)
    solver = make()
    n = system.particle_count
    out = np.full((problem.saves, n, 3), np.nan)
    chunk = 256  # (a multiple of the fast path's 64-step CUDA graphs: only a save's last < 64 steps run eagerly)
    status = "ok"
    first_s = None
    wp.synchronize_device(system.device)
    cpu = time.process_time()
    start = time.perf_counter()
    try:
        for k in range(problem.saves):
            done = 0
            if time_first and k == 0:
                system.run(solver, dt, 1)
                wp.synchronize_device(system.device)
                first_s = time.perf_counter() - start
                done = 1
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
    total = problem.saves * per_save
    setup_s = (None if first_s is None or total < 2 or status != "ok"
               else max(0.0, first_s - (wall - first_s) / (total - 1)))
    return dict(positions=out, wall_s=wall, cpu_s=cpu, evals=system.eval_count, status=status, setup_s=setup_s,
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
    outer = problem.duration / problem.saves
    fine = getattr(problem, "fine_reference", None)
    if fine is not None:  # a fine fixed-step float64 run, its error measured by halving its step
        name, dt = fine
        per_save = int(round(outer / dt))
        t0 = time.perf_counter()
        ref = _simulate(problem, builder, device, "float64", _maker(name), outer / per_save, per_save, math.inf)
        half = _simulate(problem, builder, device, "float64", _maker(name), outer / (2 * per_save), 2 * per_save,
                         math.inf)
        if ref["status"] != "ok" or half["status"] != "ok":
            raise RuntimeError(f"{problem.name}: the {name} reference diverged ({ref['status']}, {half['status']})")
        log(f"  reference: {name} float64 dt {outer / per_save:.3g} s: {ref['steps']} steps, "
            f"{time.perf_counter() - t0:.1f} s (with the halved step)")
        key = f"{name} dt {outer / (2 * per_save):.3g} s (max over saves)"
        checks = {key: float(_errors(half["positions"], ref["positions"], problem.scale).max())}
        log(f"  reference check: {key} {checks[key]:.2g}")
        return dict(positions=ref["positions"], kind=f"{name} float64 dt {outer / per_save:.3g} s",
                    floor=checks[key], checks=checks, steps=ref["steps"])
    rtol = opts["reference_rtol"]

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
               evals=None, steps=None, rejected=None, cg_iterations=None, jac_evals=None, lu=None, at_floor=False,
               rms_error=math.nan, rms_at_floor=False, setup_s=None, compile_s=None, mid_error=math.nan,
               mid_at_floor=False)
    row.update(kw)
    return row


def _finish(row, result, ref, problem) -> dict:
    row.update(status=result["status"], wall_s=result["wall_s"], cpu_s=result.get("cpu_s", math.nan),
               runs=result.get("runs", 1), evals=result["evals"],
               steps=result.get("steps"), rejected=result.get("rejected"),
               cg_iterations=result.get("cg_iterations"), jac_evals=result.get("jac_evals"), lu=result.get("lu"))
    if result["status"] == "ok":
        e = _errors(result["positions"], ref["positions"], problem.scale)
        rms = float(np.sqrt(np.mean(e**2)))
        row.update(error=float(e[-1]), max_error=float(e.max()), at_floor=bool(e[-1] < 10 * ref["floor"]),
                   rms_error=rms, rms_at_floor=bool(rms < 10 * ref["floor"]))
    return row


def _label(row) -> str:
    if row["impl"] == "scipy":
        return f"scipy {row['solver']}"
    tag = {"float64": "f64", "float32": "f32"}[row["precision"]]
    return f"{row['solver']} {tag}" + (" (tol)" if row["mode"] == "tolerance" else "")


def _costs_per_eval(builder, device, precision, clock, count=50, repeats=5) -> tuple[float, float]:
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
        for _ in range(repeats):
            t0 = clock()
            for _ in range(count):
                evaluate(y, 0.0, out=out)
            wp.synchronize_device(system.device)
            times.append((clock() - t0) / count)
        costs.append(statistics.median(times))
    return costs[0], costs[1]


def _eval_costs(builder, device, precisions, clock, count=50) -> dict:
    """``deriv_eval_s`` and ``derivative_s``: per precision, the seconds of one evaluation
    (median of 5 timings of ``count`` evaluations; 3 where ``count`` < 50)."""
    costs = {p: _costs_per_eval(builder, device, p, clock, count, 5 if count >= 50 else 3) for p in precisions}
    return dict(deriv_eval_s={p: c[0] for p, c in costs.items()}, derivative_s={p: c[1] for p, c in costs.items()})


def _numpy_cost_per_eval(builder, clock, count=50) -> float:
    from ..numpy_rhs import NumpyRHS

    system = builder.build(precision="float64")
    rhs, y = NumpyRHS(system), system.get_state().numpy()
    times = []
    for _ in range(5):
        t0 = clock()
        for _ in range(count):
            rhs(0.0, y)
        times.append((clock() - t0) / count)
    return statistics.median(times)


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
    dt0 = problem.dt0_for(name) if hasattr(problem, "dt0_for") else problem.dt0
    base = int(round(interval / dt0))
    make = _maker(name, **options)

    _warm_up(builder, device, precision, make, dt0)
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


def _not_run(row: dict, rtol: float, precision: str, refusal: str, last_wall: float, opts) -> bool:
    """Whether a tolerance sweep's row is not run, its status then set: ``refusal`` for an rtol below
    100 eps of ``precision``, a timeout where the last run's wall time [s] predicts one."""
    if rtol < 100 * float(np.finfo(precision).eps):
        row.update(status=refusal)
    elif last_wall * 1.5 > opts["max_seconds"]:
        row.update(status=f"timeout (not run: predicted > {opts['max_seconds']:g} s)")
    else:
        return False
    return True


def _tolerance_sweep(problem, builder, device, precision, name, ref, opts, log) -> list[dict]:
    rows = []
    interval = problem.duration / problem.saves
    last_wall = 0.0
    # float32 resolves no rtol below 100 eps (the solvers refuse it): its sweep ends at 2e-5
    tolerances = sorted({max(r, 2e-5) if precision == "float32" else r for r in opts["tolerances"]}, reverse=True)
    for rtol in tolerances:
        atol = rtol * problem.scale
        row = _row(problem, precision, "particledyn", name, "tolerance", rtol=rtol, atol=atol)
        if _not_run(row, rtol, precision, f"refused (rtol below 100 eps of {precision}, which the solvers refuse)",
                    last_wall, opts):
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
        if _not_run(row, rtol, "float64", "refused (rtol below 100 eps, which SciPy raises to 100 eps)", last_wall,
                    opts):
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
