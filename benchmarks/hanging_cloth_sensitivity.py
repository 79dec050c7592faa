"""Why the hanging cloth's reference has the error it has: convergence of the step halving, and the
motion's own sensitivity, at the saved times of the work-precision study's problem.

For ``particledyn bench accuracy --problems hanging-cloth-N`` (the built-in scene over ``--duration``
with 10 saves from 0.5 s on, else 5), in float64 with one solver (RK4 by default) at ``--fraction`` of its estimated
stable step dt, at each save:

- ``|x(dt) - x(dt/2)|`` and ``|x(dt/2) - x(dt/4)|`` (RMS particle distance / the cloth's 1 m) and
  their ratio: 2^p (16 for RK4) where the runs converge, near 1 where the difference is the
  motion's, not the method's;
- ``perturbed``: the distance between the run at dt and the same run with its free particles'
  initial positions moved by ``--eps`` m (seeded, normal): how much the motion amplifies a
  perturbation (``growth``: that distance / eps);
- ``float32``: the same method and step in float32 (the study's float32 twin);
- ``asymmetry``: how far the run at dt is from its mirror image (x -> -x, the scene's symmetry).

    python benchmarks/hanging_cloth_sensitivity.py --size 64 --duration 1
    python benchmarks/hanging_cloth_sensitivity.py --device cuda:0 --size 256 --duration 1

It prints a Markdown table and names the device; every run's wall time goes to stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.bench import problems
from particledyn.bench.accuracy import sweeps
from particledyn.bench.common import device_name
from particledyn.precision import resolve_device


class _Perturbed:
    """A builder whose systems start with the free particles moved by ``eps`` [m] (seeded)."""

    def __init__(self, builder, eps: float, seed: int = 1):
        self.builder, self.eps, self.seed = builder, eps, seed

    def build(self, device=None, precision="float32"):
        system = self.builder.build(device=device, precision=precision)
        if self.eps:
            y = system.get_state().numpy().reshape(2, -1, 3)  # [x, v]
            free = ~system.nailed
            y[0, free] += self.eps * np.random.default_rng(self.seed).standard_normal((system.particle_count, 3))[free]
            system.set_state(y.reshape(-1))
        return system


def _asymmetry(positions: np.ndarray, size: int) -> np.ndarray:
    """RMS distance / 2 of each save's positions [saves, n, 3] from their mirror image x -> -x."""
    g = positions.reshape(positions.shape[0], size, size, 3)
    mirror = g[:, :, ::-1].copy()
    mirror[..., 0] *= -1.0
    return np.sqrt(np.mean(np.sum((g - mirror) ** 2, axis=-1), axis=(1, 2))) / 2.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--size", type=int, default=32, help="particles per side")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s] (10 saves from 0.5 s on, else 5)")
    parser.add_argument("--solver", default="rk4", choices=["rk4", "verlet", "symplectic-euler", "midpoint"])
    parser.add_argument("--fraction", type=float, default=0.5, help="dt as a fraction of the estimated stable step")
    parser.add_argument("--eps", type=float, default=1e-12, help="the perturbation of the initial positions [m]")
    args = parser.parse_args(argv)
    try:
        resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"hanging_cloth_sensitivity.py: {e}") from None
    wp.config.quiet = True
    p = problems.hanging_cloth(args.size, args.duration)
    interval = p.duration / p.saves
    base = max(1, int(round(interval / (args.fraction * p.params["stable_dt"][args.solver]))))
    make = sweeps._maker(args.solver)

    def run(k, eps=0.0, precision="float64"):
        t0 = time.perf_counter()
        r = sweeps._simulate(p, _Perturbed(p.build(), eps), args.device, precision, make, interval / (k * base),
                             k * base, math.inf)
        print(f"  {args.solver} {precision} dt {interval / (k * base):.3g} s eps {eps:g}: {r['status']}, "
              f"{time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        if r["status"] != "ok":
            raise SystemExit(f"hanging_cloth_sensitivity.py: the run diverged ({r['status']})")
        return r["positions"]

    x1, x2, x4 = run(1), run(2), run(4)
    xp, x32 = run(1, args.eps), run(1, 0.0, "float32")
    d1, d2 = sweeps._errors(x1, x2, p.scale), sweeps._errors(x2, x4, p.scale)
    dp, d32 = sweeps._errors(x1, xp, p.scale), sweeps._errors(x1, x32, p.scale)
    asym = _asymmetry(x1, args.size)
    print(f"hanging cloth {args.size}x{args.size}, {args.solver} float64 at {args.fraction:g} of its stable step "
          f"(dt {interval / base:.3g} s), perturbation {args.eps:g} m, on {device_name(args.device)}, "
          f"warp {wp.config.version}")
    print("| t [s] | x(dt) - x(dt/2) | x(dt/2) - x(dt/4) | ratio | perturbed | growth | float32 | asymmetry |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for k in range(p.saves):
        print(f"| {(k + 1) * interval:.3g} | {d1[k]:.2e} | {d2[k]:.2e} | {d1[k] / max(d2[k], 1e-300):.1f} | "
              f"{dp[k]:.2e} | {dp[k] / args.eps:.2g} | {d32[k]:.2e} | {asym[k]:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
