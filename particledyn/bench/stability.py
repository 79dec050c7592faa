"""Stability: the measured largest stable dt of each solver against the Gershgorin prediction.

Fixed-step solvers: bisection (in log dt) between 1e-7 s and 1 s for the largest dt at which a
stiff undamped cloth stays bounded. Adaptive solvers (RK45, DOP853) are stable at any outer dt by
construction: for them the row reports the internal step their controller settles on, at their
default tolerances, over the same simulated time (omega_max h near the method's stability
limit). Every trial is capped at ``--max-run-seconds`` of wall time (a capped trial counts as
bounded so far and is flagged), and progress goes to stderr, so the benchmark ends in bounded time.
"""

from __future__ import annotations

import math
import sys
import time

from ..errors import InstabilityError
from ..solvers import make_solver
from .common import cloth_scene, device_name

__all__ = ["stability_limits"]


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
            row["note"] = "; ".join(sorted(flags))
            rows.append(row)
            log(f"  stability k={k:g} {name}: measured dt {row['measured_dt']:.3g} s "
                f"(predicted {predicted:.3g} s) in {time.perf_counter() - started:.1f} s")
    return rows
