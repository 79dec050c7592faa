"""Cloth drop: a cloth falls onto a floor plane, lands, slides a little and comes to rest.

    python examples/cloth_drop.py --out cloth_drop.rrd

Planes (``Builder.add_plane``) are colliders: they push back with a contact force while a
particle rests on them and reflect its normal velocity (restitution) when it hits them.
"""

import math


import particledyn as pd


class Example:
    def __init__(self, size: int = 20, device=None, precision: str = "float32", out: str | None = None,
                 overwrite: bool = False):
        b = pd.Builder()
        width = 1.0
        b.add_cloth_grid(size, size, width / (size - 1), origin=(-0.5 * width, 0.5, -0.5 * width),
                         mass=0.25 / size**2, stiffness=200.0, damping=0.02, bend_stiffness=20.0)
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_force(pd.Drag(0.005))
        b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.1, friction=0.5)  # the floor
        # a tilted stick-out under one corner, so that the cloth folds as it lands
        b.add_plane((0.3, 0.15, 0.3), (-0.3, 1.0, -0.3), restitution=0.1, friction=0.5)
        self.system = b.build(device=device, precision=precision)
        self.solver = pd.Verlet()
        frame_dt = 1.0 / 60.0
        self.substeps = max(1, math.ceil(frame_dt / (0.8 * self.system.max_stable_dt(self.solver))))
        self.dt = frame_dt / self.substeps
        self.recorder = pd.Recorder(out, self.system, body="cloth", overwrite=overwrite) if out else None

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
    parser = pd.examples.create_parser(__doc__, frames=120, out="cloth_drop.rrd",
                                       size=20, size_help="particles per side")
    args = parser.parse_args()
    example = pd.examples.run(
        lambda: Example(size=args.size, device=args.device, out=args.out or None, overwrite=args.force), args)
    s = example.system
    print(f"{s.step_count} steps ({s.time:.3g} s simulated) of {s.particle_count} particles; "
          f"lowest particle at y = {s.positions()[:, 1].min():.4f} m" + (f"; wrote {args.out}" if args.out else ""))
