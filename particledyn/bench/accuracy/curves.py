"""The answer of the work-precision study: the time each solver needs to reach each error level
(interpolated along its curve) and the fitted orders."""

from __future__ import annotations

import math

import numpy as np

from .sweeps import LEVELS, ORDERS, _floor, _label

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


def _curves(rows, clock="wall_s", metric="error", keep_floor=False):
    """label -> [(time, error, evals)] of the successful runs not at the reference's floor (all of
    them with ``keep_floor``: the study at scale, whose levels below the floors are not listed, so a
    run within them still reaches every listed level at or above its error); ``metric``: "error"
    (final), "rms_error" (over time) or "mid_error" (at half the span, or the horizon)."""
    floor = {"error": "at_floor", "rms_error": "rms_at_floor", "mid_error": "mid_at_floor"}[metric]
    curves = {}
    for r in rows:
        if r["status"] == "ok" and (keep_floor or not r.get(floor, False)):
            curves.setdefault(_label(r), []).append((r[clock], r[metric], r["evals"]))
    return curves


def first_to_reach(curves: dict, levels, floor: float = 0.0) -> list[dict]:
    """For each error level (those >= 10x ``floor``), which curve reaches it first and when.

    ``curves``: label -> [(wall_s, error, evals)]. Returns one dict a level: ``level``, ``first``
    (a label, or None where no curve reaches it), ``time`` [s], ``bounded`` (the first run already
    below the level: its time is an upper bound), ``all``: label -> time, fastest first."""
    out = []
    for level in levels:
        if level < 10 * floor:
            continue
        reach = {label: time_to_reach(pts, level) for label, pts in curves.items()}
        reach = {k: v for k, v in reach.items() if v is not None}
        order = sorted(reach.items(), key=lambda kv: kv[1][0])
        out.append(dict(level=level, first=order[0][0] if order else None,
                        time=order[0][1][0] if order else None, bounded=order[0][1][2] if order else None,
                        all={k: v[0] for k, v in order}))
    return out


def _summary(study) -> list[dict]:
    out = []
    for name, info in study["problems"].items():
        rows = [r for r in study["runs"] if r["problem"] == name]
        if info.get("levels"):  # the study at scale: the final error and the error over time
            claim = info["reference_detail"].get("claim_floor")  # (10x the floors: the reference's and the twin's)
            for metric in ("error", "rms_error", "mid_error"):
                if claim:
                    floor = claim[metric] / 10.0
                else:
                    floor = (info["reference_detail"].get("mid_floor", info["reference_floor"])
                             if metric == "mid_error" else info["reference_floor"])
                for e in first_to_reach(_curves(rows, study["meta"]["clock"], metric, keep_floor=bool(claim)),
                                        info["levels"], floor):
                    out.append(dict(e, problem=name, metric=metric))
            continue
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
