"""Custom force field: a user ``@wp.func`` (x, v, t) -> force, compiled into its own kernel.

    python examples/custom_field.py --out custom_field.rrd

``pd.Field(fn)`` turns any Warp function of position [m], velocity [m/s] and time [s] that
returns a force [N] into a force object; here a whirlpool that pulls particles onto a ring,
swirls them around it and lifts them in pulses.
"""


import numpy as np
import warp as wp

import particledyn as pd

RING_RADIUS = wp.constant(0.5)  # [m]


@wp.func
def whirlpool(x: wp.vec3, v: wp.vec3, t: float):
    """Force [N] on a 10 g particle: pull onto the ring, swirl about the y axis, pulsing lift."""
    radial = wp.vec3(x[0], 0.0, x[2])
    r = wp.length(radial) + 1.0e-6
    inward = radial * (-(r - RING_RADIUS) / r)
    around = wp.vec3(-x[2], 0.0, x[0]) * (0.5 / r)
    lift = wp.vec3(0.0, 1.0 - x[1] + 0.3 * wp.sin(3.0 * t), 0.0)
    return (inward * 4.0 + around + lift) * 0.01 - v * 0.01


class Example:
    def __init__(self, size: int = 500, device=None, precision: str = "float32", out: str | None = None,
                 overwrite: bool = False, seed: int = 0):
        rng = np.random.default_rng(seed)
        b = pd.Builder()
        b.add_particles(rng.uniform([-1.0, 0.5, -1.0], [1.0, 1.5, 1.0], size=(size, 3)), masses=0.01)
        b.add_force(pd.Field(whirlpool))
        self.system = b.build(device=device, precision=precision)
        self.solver = pd.RK4()
        self.substeps, self.dt = 4, 1.0 / 60.0 / 4
        self.recorder = pd.Recorder(out, self.system, body="swarm", overwrite=overwrite) if out else None

    def step(self):
        """One frame: ``substeps`` steps through the system's step loop."""
        self.system.run(self.solver, self.dt, self.substeps)

    def render(self):
        """Records the frame (returns at once: the recording is written in the background)."""
        if self.recorder is not None:
            self.recorder.log()

    def close(self):
        if self.recorder is not None:
            self.recorder.close()


if __name__ == "__main__":
    parser = pd.examples.create_parser(__doc__, frames=300, out="custom_field.rrd",
                                       size=500, size_help="particles", min_size=1)
    args = parser.parse_args()
    example = pd.examples.run(
        lambda: Example(size=args.size, device=args.device, out=args.out or None, overwrite=args.force), args)
    x = example.system.positions()
    r = np.hypot(x[:, 0], x[:, 2])
    print(f"{example.system.step_count} steps; mean distance from the ring {np.mean(np.abs(r - 0.5)):.3f} m"
          + (f"; wrote {args.out}" if args.out else ""))
