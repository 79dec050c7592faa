"""Work-precision: error against run time (and against evaluations) for every solver, with SciPy.

The method of docs/accuracy/README.md (SciML's DiffEqDevTools, Hairer-Norsett-Wanner):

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

The study runs in :mod:`.sweeps`, is read in :mod:`.curves` and written out by :mod:`.report`.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
import warp as wp

from ...solvers import SOLVERS
from .. import scipy_peer
from ..common import device_name
from ..problems import problems as make_problems
from .curves import _orders, _summary, fit_order, time_to_reach
from .report import earlier_outputs, output_files, print_summary, summary_markdown, write_outputs
from .scale import ReusingBuilder, run_scale_problem
from .sweeps import (ADAPTIVE, LEVELS, _eval_costs, _fixed_sweep, _log, _numpy_cost_per_eval, _peer_sweep, _reference,
                     _tolerance_sweep)

__all__ = ["work_precision", "write_outputs", "print_summary", "summary_markdown", "output_files", "earlier_outputs",
           "fit_order", "time_to_reach", "LEVELS"]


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
                           stiffness=args.stiffness, budget=getattr(args, "budget", None))
    meta = dict(device=device_name(device), machine=_machine(), warp=wp.config.version, numpy=np.__version__,
                scipy=scipy_peer.scipy_version(), peers=opts["peers"], no_peer=bool(getattr(args, "no_peer", False)),
                quick=opts["quick"], max_run_seconds=opts["max_seconds"], repeats=opts["repeats"], levels=opts["levels"],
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
        if problem.budget is not None:  # the study at scale: a budget, a measured reference, interleaved sweeps
            info[problem.name], rows = _scale_problem(problem, builder, device, args, opts, precisions, log)
            runs += rows
            continue
        ref = _reference(problem, builder, device, opts, log)
        info[problem.name] = dict(title=problem.title, duration=problem.duration, saves=problem.saves,
                                  scale=problem.scale, params=problem.params, reference=ref["kind"],
                                  reference_floor=ref["floor"], reference_checks=ref["checks"],
                                  **_eval_costs(builder, device, precisions, clock),
                                  numpy_rhs_s=_numpy_cost_per_eval(builder, clock))
        popts = (dict(opts, max_seconds=max(opts["max_seconds"], problem.min_run_seconds))
                 if problem.min_run_seconds else opts)
        for precision in precisions:
            # a problem that names its solvers (the hanging cloth: those that can run it) runs those by default
            for name in args.solvers or list(problem.solvers or solvers):
                runs += _fixed_sweep(problem, builder, device, precision, name, ref, popts, log)
                if name in ADAPTIVE:
                    runs += _tolerance_sweep(problem, builder, device, precision, name, ref, popts, log)
        if opts["peers"] and problem.fine_reference is None:  # (SciPy on the built-in scene: minutes a run)
            methods = scipy_peer.PEER_METHODS["all"] + (scipy_peer.PEER_METHODS["stiff"] if problem.stiff else [])
            for method in methods:
                runs += _peer_sweep(problem, builder, method, ref, opts, log)
    study = dict(meta=meta, problems=info, runs=runs)
    study["summary"] = _summary(study)
    study["orders"] = _orders(study)
    return study


def _scale_problem(problem, builder, device, args, opts, precisions, log) -> tuple[dict, list[dict]]:
    """One problem with a budget (:mod:`.scale`): float32 sweeps unless ``--precision`` says
    otherwise; no tolerance sweeps and no SciPy peers (a tolerance at scale is a step at the
    stability limit: the fixed-step sweep's first level)."""
    if args.precision in (None, "both"):
        precisions = ["float32"]
    cap = args.max_run_seconds if args.max_run_seconds is not None else 60.0
    sopts = dict(opts, max_seconds=cap, budget=getattr(args, "budget", None),
                 levels=args.levels if args.levels is not None else 8)
    t0 = time.perf_counter()
    builder = ReusingBuilder(builder)
    # (no evaluation costs here: the reference path's kernels would compile for them alone)
    costs = dict(deriv_eval_s={}, derivative_s={})
    ref, rows = run_scale_problem(problem, builder, device, precisions, args.solvers or list(problem.solvers),
                                  sopts, log)
    if ref is None:  # (no reference fits the budget: the problem's rows say so)
        ref = dict(kind="none (skipped: " + rows[0]["status"][len("skipped ("):-1] + ")", floor=0.0, checks={},
                   steps=0, check_curve=[], checked_span_s=0.0, run_s=0.0, check_s=0.0, skipped=[], twin_curves={},
                   claims={}, claim_floor=None)
    info = dict(title=problem.title, duration=problem.duration, saves=problem.saves, scale=problem.scale,
                params=problem.params, reference=ref["kind"], reference_floor=ref["floor"],
                reference_checks=ref["checks"], numpy_rhs_s=None, budget_s=problem.budget
                if sopts["budget"] is None else sopts["budget"], max_run_seconds=cap, levels=list(problem.levels),
                reference_detail={k: v for k, v in ref.items() if k != "positions"},
                precisions=precisions, study_wall_s=time.perf_counter() - t0, **costs)
    return info, rows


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
