"""Hanging cloth: a square cloth pinned at two corners swings down under gravity.

    python examples/hanging_cloth.py --out hanging_cloth.rrd
    rerun hanging_cloth.rrd

Shows the basic pipeline: a Builder with a cloth grid, nails and forces, a system built on a
device, a solver stepping it through ``system.run`` (several substeps per frame, below the
stability limit), and a ``pd.Recorder`` recording every frame (``--color-by strain`` colours the
cloth by how much its springs stretch).
"""

import math


import particledyn as pd


class Example:
    """Builds the scene; ``step`` advances one frame (1/60 s), ``render`` records it."""

    def __init__(self, size: int = 20, device=None, precision: str = "float32", out: str | None = None,
                 overwrite: bool = False, color_by: str | None = None):
        b = pd.Builder()
        width = 1.0
        grid = b.add_cloth_grid(size, size, width / (size - 1), origin=(-0.5 * width, 1.5, -0.5 * width),
                                mass=0.25 / size**2, stiffness=200.0, damping=0.02, bend_stiffness=20.0)
        b.nail([grid[0, 0], grid[0, -1]])  # the two corners of the far edge
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_force(pd.Drag(0.005))
        self.system = b.build(device=device, precision=precision)
        self.solver = pd.Verlet()
        frame_dt = 1.0 / 60.0
        # substeps: stay below 80% of the solver's estimated stable step
        self.substeps = max(1, math.ceil(frame_dt / (0.8 * self.system.max_stable_dt(self.solver))))
        self.dt = frame_dt / self.substeps
        self.recorder = pd.Recorder(out, self.system, body="cloth", overwrite=overwrite,
                                    color_by=color_by) if out else None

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
    parser = pd.examples.create_parser(__doc__, frames=120, out="hanging_cloth.rrd",
                                       size=20, size_help="particles per side")
    parser.add_argument("--color-by", choices=["strain", "speed"], default=None,
                        help="colour the cloth by spring strain or particle speed")
    args = parser.parse_args()
    if args.color_by and not args.out:  # (the colours are the recording's: it did nothing, in silence)
        parser.error(f"--color-by {args.color_by} colours the recording, and --out is '' (nothing is recorded)")
    example = pd.examples.run(
        lambda: Example(size=args.size, device=args.device, out=args.out or None, overwrite=args.force,
                        color_by=args.color_by), args)
    s = example.system
    print(f"{s.step_count} steps ({s.time:.3g} s simulated) of {s.particle_count} particles"
          + (f"; wrote {args.out}" if args.out else ""))
