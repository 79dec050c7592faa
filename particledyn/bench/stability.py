"""Stability: the measured largest stable dt of each solver against the Gershgorin prediction.

Fixed-step solvers: bisection (in log dt) between 1e-7 s and 1 s for the largest dt at which a
stiff undamped cloth stays bounded over a finite horizon (at most ``--max-steps`` steps). A
horizon cannot see slow growth (explicit Euler grows an undamped mode by sqrt(1 + (omega h)^2)
per step, the midpoint method by about 1 + (omega h)^4 / 8), so each row also measures what the
prediction predicts: the amplitude's growth per step (:func:`measured_growth`: a small
perturbation's phase-space norm over the second half of a run, in float64) at the measured dt
and at the predicted one, against the growth the stability model predicts there
(:func:`predicted_growth`). A row whose measured dt and prediction disagree (ratio outside
[1, RATIO_HIGH], or no stable dt predicted) says why in its note. Adaptive solvers (RK45, DOP853) are stable at any outer dt by
construction: for them the row reports the internal step their controller settles on, at their
default tolerances, over the same simulated time (omega_max h near the method's stability
limit). Every trial is capped at ``--max-run-seconds`` of wall time (a capped trial counts as
bounded so far and is flagged), and progress goes to stderr, so the benchmark ends in bounded time.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..errors import InstabilityError
from ..solvers import make_solver
from ..solvers.stability import _mode_eigenvalues
from .common import cloth_scene, device_name

__all__ = ["stability_limits", "predicted_growth", "measured_growth", "implied_omega", "RATIO_HIGH"]

#: Measured / predicted dt above this is a disagreement that the row explains (the Gershgorin
#: bound overestimates omega_max by at most ~2 on these cloths, so a safe bound's ratio is 1 to ~2).
RATIO_HIGH = 4.0


def predicted_growth(solver, h: float, omega_max: float, damping_floor=(0.0, 0.0)) -> float:
    """The growth per step of the fastest-growing mode, max |mu|, that the stability model predicts.

    Modes omega in (0, omega_max] with modal damping c + r omega^2 (``damping_floor`` = (c, r)).
    Explicit Runge-Kutta: mu = R(h lambda) of the method's stability polynomial. Symplectic Euler
    and Verlet: the eigenvalues of the step's 2 x 2 matrix [[1 - h^2 w^2, h (1 - h c)],
    [-h w^2, 1 - h c]] (Verlet's undamped step has the same characteristic polynomial). NaN for
    other solvers (implicit: <= 1 by construction; adaptive: no fixed h).
    """
    c, r = damping_floor
    if hasattr(solver, "stability_polynomial"):
        lam = _mode_eigenvalues(omega_max, c, r)
        poly = np.asarray(solver.stability_polynomial, dtype=float)[::-1]
        return float(np.max(np.abs(np.polyval(poly, h * lam))))
    if hasattr(solver, "stability_limit"):
        w = omega_max * np.concatenate([np.geomspace(1e-4, 1.0, 400), np.linspace(0.9, 1.0, 101)])
        cw = c + r * w**2
        m = np.empty((w.size, 2, 2))
        m[:, 0, 0], m[:, 0, 1] = 1.0 - (h * w) ** 2, h * (1.0 - h * cw)
        m[:, 1, 0], m[:, 1, 1] = -h * w**2, 1.0 - h * cw
        return float(np.max(np.abs(np.linalg.eigvals(m))))
    return math.nan


def measured_growth(builder, name: str, dt: float, steps: int, omega: float, *, device="cpu",
                    eps: float = 1e-7, seed: int = 0) -> float:
    """The amplitude's measured growth per step at ``dt``: two float64 copies of the scene, one
    perturbed by ``eps`` [m, m/s] (free particles, random), run ``steps`` steps side by side; the
    growth is (|d(steps)| / |d(steps / 2)|)^(2 / steps) of their difference's phase-space norm
    |d|^2 = omega^2 |dx|^2 + |dv|^2 (the second half only: by then the fastest-growing mode
    dominates the perturbation). inf if the run blows up."""
    systems = [builder.build(device=device, precision="float64") for _ in range(2)]
    for s in systems:
        s.check_stability = False
        s.blowup_limit = 1e6
    n3 = 3 * systems[0].particle_count
    free = np.repeat(~np.asarray(systems[0].nailed, dtype=bool), 3)
    base = systems[0].get_state().numpy().astype(np.float64)
    kick = np.random.default_rng(seed).standard_normal(base.size) * eps * np.concatenate([free, free])
    systems[1].set_state(base + kick)
    solvers = [make_solver(name), make_solver(name)]

    def gap() -> float:
        d = systems[1].get_state().numpy() - systems[0].get_state().numpy()
        return math.sqrt(omega**2 * float(d[:n3] @ d[:n3]) + float(d[n3:] @ d[n3:]))

    half = max(1, steps // 2)
    try:
        for s, solver in zip(systems, solvers):
            s.run(solver, dt, half)
        first = gap()
        for s, solver in zip(systems, solvers):
            s.run(solver, dt, half)
        second = gap()
    except (InstabilityError, RuntimeError):
        return math.inf
    if not (first > 0.0 and math.isfinite(second)):
        return math.inf if not math.isfinite(second) else math.nan
    return (second / first) ** (1.0 / half)


def implied_omega(solver, h: float, growth: float, omega_max: float) -> float:
    """The top angular frequency [rad/s] that the measured ``growth`` per step implies under the
    solver's stability model at step ``h``: the omega in (0, 4 omega_max] with
    ``predicted_growth(solver, h, omega) == growth`` (bisection; growth rises with omega for these
    methods). NaN where the growth is within 1e-4 of 1 (nothing measurable) or the model has none."""
    if not (math.isfinite(growth) and growth > 1.0 + 1e-4) or math.isnan(predicted_growth(solver, h, omega_max)):
        return math.nan
    lo, hi = 0.0, 4.0 * omega_max
    if predicted_growth(solver, h, hi) < growth:
        return math.nan
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if predicted_growth(solver, h, mid) < growth else (lo, mid)
    return 0.5 * (lo + hi)


def _excess(g: float) -> str:
    """``1 + 0.029`` / ``1 - 1.4e-06`` for a growth per step."""
    return f"1 {'+' if g >= 1.0 else '-'} {abs(g - 1.0):.2g}" if math.isfinite(g) else str(g)


def _why(row: dict, steps: int) -> list[str]:
    """Why a fixed-step row's measured dt and prediction disagree (nothing when they agree)."""
    name, predicted, found, ratio = row["solver"], row["predicted_dt"], row["measured_dt"], row["ratio"]
    gp, gm = row.get("growth_predicted", math.nan), row.get("growth_measured", math.nan)
    implied = row.get("omega_implied", math.nan)
    growth = (f"growth per step at the measured dt {_excess(gm)} measured, {_excess(gp)} predicted at the "
              f"Gershgorin omega_max {row['omega_max']:.3g} rad/s"
              + (f"; the measured growth implies omega = {implied:.3g} rad/s" if math.isfinite(implied) else ""))
    if predicted == 0.0 and found > 0.0:
        return [f"no dt is stable: {name} grows every undamped mode at any dt ({growth}); the measured dt "
                f"only stays below the blow-up threshold within {steps} steps"]
    if predicted == math.inf or found == math.inf:
        return [] if predicted == found else [f"measured {found:.3g} s, predicted {predicted:.3g} s"]
    if math.isfinite(ratio) and ratio > RATIO_HIGH:
        at = row.get("growth_at_predicted", math.nan)
        return [f"stable in theory only up to the predicted dt (measured growth there {_excess(at)} per step); "
                f"beyond it the growth is too slow to blow up within {steps} steps ({growth})"]
    if math.isfinite(ratio) and ratio < 1.0:
        return [f"unstable below the predicted dt: the bound is not safe here ({growth})"]
    return []


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def stability_limits(args, log=_log) -> list[dict]:
    """Largest dt (bisection) at which each solver keeps a stiff cloth bounded, against the prediction."""
    rows = []
    cap = getattr(args, "max_run_seconds", None) or 10.0
    for k in args.stiffnesses:
        b = cloth_scene(args.size, stiffness=k, damping=0.0)
        probe = b.build(device=args.device, precision=args.precision)
        w = probe.omega_max()
        for name in args.solvers:
            solver = make_solver(name)
            predicted = probe.max_stable_dt(solver)
            started = time.perf_counter()
            flags = set()

            def trial(dt, steps, chunk=10):
                """'stable', 'unstable' or 'timeout' after ``steps`` steps of ``dt`` (the cap is
                checked every ``chunk`` steps)."""
                system = b.build(device=args.device, precision=args.precision)
                system.blowup_limit = 1e3  # a cloth of size 1 m leaving a 1 km box has blown up
                system.check_stability = False  # measured, not refused up front
                system.watchdog_every = 10
                s = make_solver(name)
                t0 = time.perf_counter()
                try:
                    done = 0
                    while done < steps:
                        n = min(chunk, steps - done)
                        system.run(s, dt, n)
                        done += n
                        if time.perf_counter() - t0 > cap and done < steps:
                            flags.add(f"trial at dt {dt:.3g} s capped at {cap:g} s")
                            return "timeout", s, system
                    return "stable", s, system
                except (InstabilityError, RuntimeError):
                    return "unstable", s, system

            def steps_for(dt):
                return int(min(args.max_steps, max(50, args.duration / dt)))

            row = dict(device=device_name(args.device), precision=args.precision, solver=name, stiffness=k,
                       omega_max=w, predicted_dt=predicted)
            if getattr(solver, "adaptive", False):
                # any outer dt is stable: report the controller's internal step instead
                outer = args.duration / 10
                result, s, system = trial(outer, 10, chunk=1)
                internal = (system.time / s.accepted_steps) if s.accepted_steps else math.nan
                row.update(measured_dt=math.inf if result != "unstable" else 0.0, internal_dt=internal,
                           omega_h=internal * w, ratio=math.nan)
            else:
                lo, hi = 1e-7, 1.0
                if trial(lo, steps_for(lo))[0] == "unstable":
                    found = 0.0
                elif trial(hi, steps_for(hi))[0] != "unstable":
                    found = math.inf
                else:
                    for _ in range(args.bisections):
                        mid = math.sqrt(lo * hi)
                        lo, hi = (mid, hi) if trial(mid, steps_for(mid))[0] != "unstable" else (lo, mid)
                    found = lo
                row.update(measured_dt=found,
                           ratio=(found / predicted) if predicted not in (0.0, math.inf) and found else math.nan)
                horizon = steps_for(found) if 0.0 < found < math.inf else args.max_steps
                if 0.0 < found < math.inf:
                    row.update(growth_predicted=predicted_growth(solver, found, w, probe.damping_floor()),
                               growth_measured=measured_growth(b, name, found, horizon, w, device=args.device))
                    row["omega_implied"] = implied_omega(solver, found, row["growth_measured"], w)
                if 0.0 < predicted < math.inf:
                    row["growth_at_predicted"] = measured_growth(b, name, predicted, args.max_steps, w,
                                                                 device=args.device)
                flags.update(_why(row, horizon))
            if getattr(solver, "adaptive", False):
                flags.add(f"adaptive: stable at any outer dt; its internal step has omega h = {row['omega_h']:.2g}")
            row["note"] = "; ".join(sorted(flags))
            rows.append(row)
            log(f"  stability k={k:g} {name}: measured dt {row['measured_dt']:.3g} s "
                f"(predicted {predicted:.3g} s) in {time.perf_counter() - started:.1f} s")
    return rows
