"""Work-precision at scale: a large hanging cloth for a long span under a wall-time budget.

A problem with a ``budget`` (the hanging cloths, ``--problems hanging-cloth-N``) runs here instead
of the plain sweeps:

- **Reference.** A fine fixed-step float64 explicit run, the most accurate of the problem's
  ``reference_candidates`` (solver, fraction of its estimated stable step) whose cost fits half of
  the budget with its checks: its per-step cost is timed on a short run first (after one that
  captures its graphs). Its own error is measured by running it again at half its step, over the
  whole span when that fits too, else over the first saves that fit (said so in the report): the
  estimate is the difference times 2^p / (2^p - 1), p the solver's order (the step-halving
  estimate of the coarser run's error), at each save checked.
- **The precision twin.** The reference's method at its own step, run again in each sweep
  precision below float64 (float32): only the arithmetic differs, so its distance from the
  reference at each save is what that precision's rounding alone becomes through the motion.
  The hanging cloth's fall is unstable (a perturbation of 1e-12 of the initial positions grows
  to ~4e-5 by 0.5 s at 32 x 32 and to ~1e-3 by 0.3 s at 64 x 64, while RK4's step halving there
  still converges at order 4), so this, not the reference, bounds what a float32 run can be told
  apart from at late times.
- **Claims.** At each save nothing below 10x the larger of the reference's error and the twin's
  distance is claimed (:func:`claim_floors`); the **horizon** is the last save up to which the
  problem's ``horizon_level`` (1e-3) can be claimed at every save (:func:`claim_horizon`; the first
  save where none can), and ``mid_error`` is each run's error there.
- **Sweeps.** Every solver that can run the problem, at fixed steps dt0 / 2^(j/q) (explicit ones
  from 0.8 of their stable step, implicit ones from the largest step <= 1/60 s dividing a save
  interval), one run a point, their levels interleaved (every solver's first level, then every
  second level, ...) so each solver gets its cheapest points before any gets its finest. A run
  is not started where its predicted wall time (the per-step cost timed at warm-up, then the last
  level's time) passes the per-run cap or the budget left; it is listed as skipped, with why.
- **Times.** ``compile_s``: the warm-up (compilation, a first system and a few timed steps);
  ``setup_s``: the timed run's first step beyond a typical step (the multigrid hierarchy's
  set-up); ``wall_s``: the whole timed run, set-up included (what a user waits for after
  compiling).
- **Errors.** ``error``: RMS particle distance / scale at the end; ``rms_error``: the RMS of that
  over the saved times (the error over time); ``max_error``: the largest; ``mid_error``: at the
  horizon. A run within the claims' floors is marked ``at_floor`` (``rms_at_floor``,
  ``mid_at_floor``) and not used for claims; a sweep stops once all three are.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ...errors import InstabilityError
from .sweeps import ADAPTIVE, ORDERS, _errors, _finish, _label, _maker, _progress, _row, _simulate, _warm_up

__all__ = ["run_scale_problem", "choose_reference", "reference_error", "claim_floors", "claim_horizon", "interleave",
           "ReusingBuilder"]


def _per_step(builder, device, precision, make, dt, steps) -> tuple[float, float]:
    """(compile-and-warm-up seconds, seconds a step): a throwaway system compiles and takes 2 steps
    and ``steps`` more (capturing its graphs), then ``steps`` more are timed, twice (the faster)."""
    import warp as wp

    t0 = time.perf_counter()
    _warm_up(builder, device, precision, make, dt)
    compile_s = time.perf_counter() - t0
    system = builder.build(device=device, precision=precision)
    system.check_stability = False
    solver = make()
    system.run(solver, dt, 2)
    system.run(solver, dt, steps)  # (captures the step graphs, two on a GPU: not a step's cost)
    wp.synchronize_device(system.device)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(2):  # (the faster of two: a shared machine's passing load is not the step's cost)
        t0 = time.perf_counter()
        system.run(solver, dt, steps)
        wp.synchronize_device(system.device)
        times.append((time.perf_counter() - t0) / steps)
    return compile_s, min(times)


def choose_reference(candidates, costs, duration: float, saves: int, budget: float, extra: float = 0.0):
    """Picks the reference run and how far its step-halving check reaches.

    Args:
        candidates: (name, dt [s]) of the candidate runs, most accurate first.
        costs: Seconds a step of each candidate (same order).
        duration: Simulated time [s]. saves: Saved times over it.
        budget: Seconds the reference may take (full run plus check).
        extra: Further runs of the candidate's whole length that must fit with it (the precision
            twins of the reference, ``_reference``).

    Returns:
        (index, saves checked): the first candidate whose full run, the extra runs and a full-span
        check at half its step (twice its run) fit; else the first whose run and extra runs fit with
        the check over the most saves that fit (at least one); None where none fits with one save
        checked.
    """
    runs = [c * duration / dt for (_, dt), c in zip(candidates, costs)]
    for i, run in enumerate(runs):
        if (3.0 + extra) * run <= budget:
            return i, saves
    for i, run in enumerate(runs):
        per_save = 2.0 * run / saves
        if (1.0 + extra) * run + per_save <= budget:
            return i, max(1, min(saves, int((budget - (1.0 + extra) * run) // per_save)))
    return None


def reference_error(coarse: np.ndarray, fine: np.ndarray, scale: float, order: int) -> np.ndarray:
    """Step-halving estimate of the coarser run's error at each saved time: the RMS particle
    distance / ``scale`` between the runs at dt (``coarse``) and dt / 2 (``fine``), both [saves, n, 3],
    times 2^p / (2^p - 1) (p = ``order``: the coarse error e and the fine one e / 2^p differ by
    e (1 - 2^-p))."""
    return _errors(coarse, fine, scale) * (2.0**order / (2.0**order - 1.0))


def claim_floors(check_curve, twin_curve, saves: int) -> np.ndarray:
    """The error below which nothing is claimed, at each save (shape [saves]): 10x the larger of the
    reference's own error (``check_curve``, over the saves checked; infinite beyond them: the
    reference's error there is not known) and the precision twin's distance from the reference
    (``twin_curve``, None in float64: what the sweep precision's rounding alone becomes by each save)."""
    check = np.asarray(check_curve, float)
    floor = np.full(saves, math.inf)
    floor[:check.size] = check
    if twin_curve is not None:
        floor = np.maximum(floor, np.asarray(twin_curve, float))
    return 10.0 * floor


def claim_horizon(floors, level: float) -> int:
    """The index of the last save up to which ``level`` can be claimed at every save (``floors``
    <= level from the first save on); 0 where not even the first save allows it."""
    ok = np.asarray(floors) <= level
    if ok.all():
        return max(0, ok.size - 1)
    return max(0, int(np.argmin(ok)) - 1)


def interleave(sweeps):
    """Yields (sweep, level) round-robin: every sweep's level 0, then every level 1, ...; a sweep
    whose ``next_level()`` returns None is dropped."""
    active = list(sweeps)
    while active:
        still = []
        for s in active:
            level = s.next_level()
            if level is None:
                continue
            yield s, level
            still.append(s)
        active = still


def _reference(problem, builder, device, budget, log, precisions=("float32",)) -> dict:
    candidates = [(name, dt) for name, dt in problem.reference_candidates]
    twins = [p for p in precisions if p != "float64"]
    extra = float(len(twins))  # (a twin in float32 costs at most the float64 run)
    costs, compile_s = [], 0.0
    for name, dt in candidates:  # (each candidate's step timed: a compile and a few steps, two graphs on a GPU)
        c, per = _per_step(builder, device, "float64", _maker(name), dt, _timing_steps(device, 10**9))
        compile_s += c
        costs.append(per)
        if (3.0 + extra) * per * problem.duration / dt <= budget:
            break  # the most accurate that fits with its full check: the rest need not be timed
    pick = choose_reference(candidates[:len(costs)], costs, problem.duration, problem.saves, budget, extra)
    if pick is None:
        cheapest = min(c * problem.duration / dt for (_, dt), c in zip(candidates, costs))
        raise _NoReference(f"no reference fits: the cheapest run alone takes {cheapest:.3g} s (predicted), with "
                           f"one save checked more than {budget:.3g} s, half the budget (raise --budget)")
    index, checked = pick
    name, dt = candidates[index]
    interval = problem.duration / problem.saves
    per_save = int(round(interval / dt))
    predicted = costs[index] * problem.duration / dt
    t0 = time.perf_counter()  # (each run capped at twice its prediction and 10 s: a slower one is not waited for)
    ref = _simulate(problem, builder, device, "float64", _maker(name), interval / per_save, per_save,
                    2.0 * predicted + 10.0)
    run_s = time.perf_counter() - t0
    half_problem = _Span(problem, checked)
    t0 = time.perf_counter()
    half = _simulate(half_problem, builder, device, "float64", _maker(name), interval / (2 * per_save),
                     2 * per_save, 2.0 * 2.0 * predicted * checked / problem.saves + 10.0)
    check_s = time.perf_counter() - t0
    if "timeout" in (ref["status"], half["status"]):
        raise _NoReference(f"the {name} reference passed twice its predicted {predicted:.3g} s")
    if ref["status"] != "ok" or half["status"] != "ok":
        raise RuntimeError(f"{problem.name}: the {name} reference diverged ({ref['status']}, {half['status']})")
    curve = reference_error(ref["positions"][:checked], half["positions"], problem.scale, ORDERS[name])
    span = checked * interval
    key = (f"{name} at dt / 2 over the first {span:g} s" if checked < problem.saves else f"{name} at dt / 2")
    floor = float(curve.max())
    log(f"  reference: {name} float64 dt {dt:.3g} s, {ref['steps']} steps, {run_s:.1f} s; its error by halving "
        f"the step over {span:g} s of {problem.duration:g} s ({check_s:.1f} s): {floor:.2g}")
    twin_curves, twin_s = {}, {}
    for p in twins:  # the same method and step in the sweep's precision: its rounding, amplified by the motion
        t0 = time.perf_counter()
        twin = _simulate(problem, builder, device, p, _maker(name), interval / per_save, per_save,
                         2.0 * predicted + 10.0)
        twin_s[p] = time.perf_counter() - t0
        if twin["status"] != "ok":
            raise _NoReference(f"the {name} reference's {p} twin did not finish ({twin['status']})")
        twin_curves[p] = [float(v) for v in _errors(twin["positions"], ref["positions"], problem.scale)]
        log(f"  {p} twin (the reference's method and step in {p}, {twin_s[p]:.1f} s): from the reference "
            + ", ".join(f"{v:.2g}" for v in twin_curves[p]))
    floors = {p: claim_floors(curve, twin_curves.get(p), problem.saves) for p in precisions}
    level = getattr(problem, "horizon_level", 1e-3)
    horizon = min(claim_horizon(f, level) for f in floors.values())
    claims = {p: dict(error=float(f[-1]), rms_error=float(np.sqrt(np.mean(f**2))), mid_error=float(f[horizon]),
                      curve=[float(v) for v in f]) for p, f in floors.items()}
    log(f"  claims: from 10x the larger of the reference's error and the twin's; at the end "
        + ", ".join(f"{p} >= {c['error']:.2g}" for p, c in claims.items())
        + f"; the horizon (the last save up to which {level:g} can be claimed, else the first): "
        f"t = {(horizon + 1) * interval:g} s")
    skipped = [f"reference {c[0]} dt {c[1]:.3g} s: predicted {3 * cost * problem.duration / c[1]:.3g} s with its "
               f"check > {budget:.3g} s" for c, cost in zip(candidates[:index], costs[:index])]
    return dict(positions=ref["positions"], kind=f"{name} float64 dt {dt:.3g} s", floor=floor,
                checks={key + " (max over the saves checked)": floor}, steps=ref["steps"],
                check_curve=[float(v) for v in curve], checked_span_s=span, run_s=run_s, check_s=check_s,
                compile_s=compile_s, dt=dt, solver=name, skipped=skipped,
                mid_floor=min(c["mid_error"] for c in claims.values()) / 10.0, mid_index=horizon,
                mid_time_s=(horizon + 1) * interval, horizon_level=level, twin_curves=twin_curves, twin_s=twin_s,
                claims=claims, claim_floor={m: min(c[m] for c in claims.values())
                                            for m in ("error", "rms_error", "mid_error")})


def _timing_steps(device, steps: int) -> int:
    """Steps of a cost-timing run: about 1% of a run's, 3 to 50 (130 on a GPU: two 64-step graphs and
    more, as the timed runs replay them)."""
    return min(130 if str(device).startswith("cuda") else 50, max(3, steps // 100))


class _NoReference(Exception):
    pass


class _Span:
    """A problem's first ``saves`` saves (the reference's check over part of the span)."""

    def __init__(self, problem, saves):
        self.saves = saves
        self.scale = problem.scale


class _Sweep:
    """One solver's fixed-step sweep at scale, one level at a time (see :func:`interleave`)."""

    def __init__(self, problem, builder, device, precision, name, ref, opts, study):
        self.problem, self.builder, self.device, self.precision = problem, builder, device, precision
        self.name, self.ref, self.opts, self.study = name, ref, opts, study
        self.options = {"adaptive": False} if name in ADAPTIVE else {}
        self.q = max(1, round(ORDERS[name] / 2))
        self.interval = problem.duration / problem.saves
        self.base = int(round(self.interval / problem.dt0_for(name)))
        self.make = _maker(name, **self.options)
        self.j, self.last, self.predicted, self.done = 0, 0, None, False
        self.compile_s = None

    def next_level(self):
        if self.done or self.j >= self.opts["levels"]:
            return None
        per_save = max(self.last + 1, int(round(self.base * 2.0 ** (self.j / self.q))))
        self.last, self.j = per_save, self.j + 1
        return per_save

    def run(self, per_save, log) -> dict:
        problem, dt = self.problem, self.interval / per_save
        row = _row(problem, self.precision, "particledyn", self.name, "fixed dt", dt=dt)
        steps = per_save * problem.saves
        if self.compile_s is None:
            if self.study.left() < 1.0:
                return self._skip(row, "skipped (the budget is spent)")
            try:
                self.compile_s, per = _per_step(self.builder, self.device, self.precision, self.make, dt,
                                                _timing_steps(self.device, steps))
            except InstabilityError as e:
                return self._skip(row, "diverged at warm-up: " + str(e).split(";")[0])
            self.predicted = per * steps
        row["compile_s"] = self.compile_s
        cap, left = self.opts["max_seconds"], self.study.left()
        if self.predicted > min(cap, left):
            why = f"per-run cap {cap:g} s" if cap <= left else f"budget left {left:.3g} s"
            return self._skip(row, f"skipped (predicted {self.predicted:.3g} s > {why}; smaller dt not run)")
        result = _simulate(problem, self.builder, self.device, self.precision, self.make, dt, per_save,
                           min(cap, left) * 1.2 + 1.0, time_first=True)
        _finish(row, result, self.ref, problem)
        row["setup_s"] = result.get("setup_s")
        if row["status"] == "ok":  # the error at each save (the JSON's, not the CSV's) and at the horizon
            row["save_errors"] = [float(v) for v in _errors(result["positions"], self.ref["positions"], problem.scale)]
            row["mid_error"] = row["save_errors"][self.ref["mid_index"]]
            claim = self.ref["claims"][self.precision]  # (10x the floors of this precision)
            row["at_floor"] = bool(row["error"] < claim["error"])
            row["rms_at_floor"] = bool(row["rms_error"] < claim["rms_error"])
            row["mid_at_floor"] = bool(row["mid_error"] < claim["mid_error"])
        _progress(log, row)
        if row["status"] != "ok":
            self.done = True
        else:
            self.predicted = 2.0 ** (1.0 / self.q) * row["wall_s"]
            if ((row["at_floor"] and row["rms_at_floor"] and row["mid_at_floor"])
                    or row["error"] < 10.0 * float(np.finfo(self.precision).eps)):
                self.done = True  # within 10x of the floors everywhere: finer steps measure nothing claimable
        return row

    def _skip(self, row, status) -> dict:
        row.update(status=status)
        self.done = True
        return row


class ReusingBuilder:
    """Builds each (device, precision) system once and hands it back reset to its initial state
    (building a 1024 x 1024 cloth takes seconds of host time, more than many runs): the state,
    time, step and evaluation counts as built, no steppers kept, every cache marked stale. A
    solver made afresh for each run sets itself up again (a multigrid hierarchy: ``setup_s``)."""

    def __init__(self, builder):
        self.builder = builder
        self._systems = {}

    def build(self, device=None, precision="float32"):
        key = (str(device), str(precision))
        hit = self._systems.get(key)
        if hit is None:
            system = self.builder.build(device=device, precision=precision)
            self._systems[key] = (system, system.get_state().numpy().copy())
            return system
        system, y0 = hit
        system.release_steppers()
        system.set_state(y0)
        system.time, system.step_count, system.eval_count = 0.0, 0, 0
        system.mark_changed()
        return system


class _Budget:
    def __init__(self, seconds):
        self.end = time.perf_counter() + seconds

    def left(self) -> float:
        return self.end - time.perf_counter()


def run_scale_problem(problem, builder, device, precisions, names, opts, log) -> tuple[dict, list[dict]]:
    """The reference (see the module) and every named solver's sweep under ``problem.budget``
    seconds (or ``opts['budget']``); returns (the reference's dict, rows)."""
    budget = opts.get("budget") or problem.budget
    clock = _Budget(budget)
    t0 = time.perf_counter()
    try:
        ref = _reference(problem, builder, device, 0.5 * budget, log, precisions)
    except _NoReference as e:
        log(f"  {problem.name} skipped: {e}")
        return None, [dict(_row(problem, p, "particledyn", n, "fixed dt"), status=f"skipped ({e})")
                      for p in precisions for n in names]
    ref["wall_s"] = time.perf_counter() - t0
    rows = []
    sweeps = [_Sweep(problem, builder, device, p, n, ref, opts, clock) for p in precisions for n in names]
    for sweep, per_save in interleave(sweeps):
        row = sweep.run(per_save, log)
        if row["status"].startswith("skipped"):
            log(f"  {row['precision']} {_label(row):22s} dt {row['dt']:.3g}  {row['status']}")
        rows.append(row)
    return ref, rows
