"""Stability: the measured largest stable dt of each solver against the Gershgorin prediction."""

from __future__ import annotations

import math

from ..errors import InstabilityError
from ..solvers import make_solver
from .common import cloth_scene, device_name

__all__ = ["stability_limits"]


def stability_limits(args) -> list[dict]:
    """Largest dt (bisection) at which each solver keeps a stiff cloth bounded, against the prediction."""
    rows = []
    for k in args.stiffnesses:
        b = cloth_scene(args.size, stiffness=k, damping=0.0)
        probe = b.build(device=args.device, precision=args.precision)
        w = probe.omega_max()
        for name in args.solvers:
            solver = make_solver(name)
            predicted = probe.max_stable_dt(solver)

            def stable(dt):
                system = b.build(device=args.device, precision=args.precision)
                system.blowup_limit = 1e3  # a cloth of size 1 m leaving a 1 km box has blown up
                system.check_stability = False  # measured, not refused up front
                system.watchdog_every = 10
                s = make_solver(name)
                try:
                    for _ in range(int(min(args.max_steps, max(50, args.duration / dt)))):
                        s.step(system, dt)
                    return True
                except (InstabilityError, RuntimeError):
                    return False

            lo, hi = 1e-7, 1.0
            if not stable(lo):
                found = 0.0
            elif stable(hi):
                found = math.inf
            else:
                for _ in range(args.bisections):
                    mid = math.sqrt(lo * hi)
                    lo, hi = (mid, hi) if stable(mid) else (lo, mid)
                found = lo
            rows.append(dict(device=device_name(args.device), solver=name, stiffness=k, omega_max=w,
                             predicted_dt=predicted, measured_dt=found,
                             ratio=(found / predicted) if predicted not in (0.0, math.inf) and found else math.nan))
    return rows
