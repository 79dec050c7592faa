"""A stiff cloth (spring stiffness / particle mass = 2e6) at one step per frame: only implicit Euler runs it.

    python examples/stiff_cloth.py                        # implicit Euler, dt = 1/60 s, 120 frames
    python examples/stiff_cloth.py --out stiff.rrd        # also write a Rerun recording
    python examples/stiff_cloth.py --solver rk4           # refused: RK4 needs dt < 4e-4 s here
    python examples/stiff_cloth.py --solver rk4 --allow-unstable   # ... and blows up if forced
    python examples/stiff_cloth.py --solver rk45          # runs, with ~50 internal steps per frame

The cloth (particledyn.scenes.stiff.stiff_cloth) is pinned at two corners and swings down under
gravity. The script prints the Gershgorin estimate of the largest stable step for RK4 and, for
implicit Euler, the CG iterations per frame.
"""

from __future__ import annotations

import argparse
import math
import sys
import time


import particledyn as pd
from particledyn.scenes.stiff import stiff_cloth


class Example:
    """The stiff cloth, advanced one frame (one solver step of ``dt``) per ``step()``."""

    def __init__(self, *, device="cpu", size=32, solver="implicit-euler", dt=1.0 / 60.0, precision="float32"):
        self.system = stiff_cloth(size).build(device=device, precision=precision)
        # RK45 at cloth-visual accuracy: in float32, much tighter tolerances only chase rounding noise
        options = {"rtol": 1e-4, "atol": 1e-6} if solver == "rk45" else {}
        self.solver = pd.make_solver(solver, **options)
        pd.validate.step_in_range(dt, self.system.precision)  # a step the precision holds (SceneError), before any file
        self.dt = dt
        self.frame = 0

    def step(self):
        """One frame: one step of ``dt`` through the system's step loop."""
        self.system.run(self.solver, self.dt, 1)
        self.frame += 1

    def summary(self) -> str:
        x = self.system.positions()
        line = f"frame {self.frame:4d}  t = {self.system.time:6.3f} s  lowest y = {x[:, 1].min():.4f} m"
        if isinstance(self.solver, pd.ImplicitEuler):
            line += f"  CG iterations {self.solver.last_iterations:4d} (residual {self.solver.last_residual:.1e})"
        if isinstance(self.solver, pd.RK45):
            line += f"  internal steps {self.solver.accepted_steps} accepted, {self.solver.rejected_steps} rejected"
        return line


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help='"cpu" or "cuda:0"')
    parser.add_argument("--num-frames", type=pd.examples.at_least(0, "--num-frames"), default=120,
                        help="frames to simulate (one step each)")
    parser.add_argument("--out", default=None, help="optional .rrd recording to write")
    parser.add_argument("--force", action="store_true", help="let --out replace an existing file")
    parser.add_argument("--solver", default="implicit-euler", choices=sorted(pd.SOLVERS), help="solver (CLI name)")
    parser.add_argument("--size", type=pd.examples.at_least(2, "--size"), default=32, help="particles per cloth side")
    parser.add_argument("--dt", type=pd.examples.positive_float, default=1.0 / 60.0, help="step [s] (one per frame)")
    parser.add_argument("--precision", default="float32", choices=["float32", "float64"])
    parser.add_argument("--allow-unstable", action="store_true",
                        help="run an explicit solver beyond its stable step anyway (to watch it blow up)")
    parser.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, module loads)")
    args = parser.parse_args(argv)
    if args.force and not args.out:  # (it did nothing, in silence)
        parser.error("--force lets --out replace an existing file: give it with --out FILE.rrd")
    pd.init_warp(verbose=args.verbose)

    try:
        example = Example(device=args.device, size=args.size, solver=args.solver, dt=args.dt,
                          precision=args.precision)
    except pd.SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    system = example.system
    rk4_dt = system.max_stable_dt(pd.RK4())
    print(f"{system.particle_count} particles, omega_max ~ {system.omega_max():.0f} rad/s; "
          f"RK4 would need dt < {rk4_dt:.2e} s ({math.ceil(args.dt / rk4_dt)} steps per frame), "
          f"{args.solver} takes dt = {args.dt:.4g} s")
    limit = system.max_stable_dt(example.solver)
    if args.dt > limit and not args.allow_unstable:
        print(f"error: {args.solver} is unstable at dt = {args.dt:.3g} s (its limit here is {limit:.3g} s); "
              f"use --solver implicit-euler (or --allow-unstable to watch it blow up)", file=sys.stderr)
        return 2
    if args.dt > limit:  # --allow-unstable: the system's own check off too (it refused the first step); the
        system.check_stability = False  # watchdog still stops the blow-up

    try:
        recorder = pd.Recorder(args.out, system, body="cloth", overwrite=args.force) if args.out else None
    except pd.RecordingError as e:
        exists = isinstance(e.cause, FileExistsError)
        print(f"error: {args.out} already exists: add --force to replace it" if exists else f"error: {e}",
              file=sys.stderr)
        return 2

    start = time.perf_counter()
    error = None
    try:
        for _ in range(args.num_frames):
            example.step()
            if recorder is not None:
                recorder.log()
            if example.frame % 20 == 0 or example.frame == args.num_frames:
                print(example.summary())
    except (pd.InstabilityError, pd.RecordingError) as e:
        error = e
    finally:
        if recorder is not None:
            try:
                recorder.close()
            except pd.RecordingError as e:
                error = error or e
    if error is not None:
        print(f"error: {error}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - start
    print(f"{args.num_frames} frames in {wall:.2f} s wall ({1e3 * wall / max(1, args.num_frames):.1f} ms per frame)"
          + (f"; recording: {args.out}" if args.out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
