"""Rope: particles joined by springs, with angle springs for bending, nailed at one end.

    python examples/rope.py --out rope.rrd

Angle springs (``Builder.add_angle_springs``) are an n-ary force over particle triples: they
resist bending at the middle particle. Resolution-independent parameters (axial stiffness EA,
bending stiffness EI) give per-segment spring constants ks = EA / s and k = EI / s.
"""

import math

import numpy as np

import particledyn as pd


class Example:
    def __init__(self, size: int = 48, device=None, precision: str = "float32", out: str | None = None,
                 overwrite: bool = False):
        n, length = size, 1.0
        x = np.zeros((n, 3))
        x[:, 0] = np.linspace(0.0, length, n)  # horizontal, 1.5 m up
        x[:, 1] = 1.5
        b = pd.Builder()
        idx = b.add_particles(x, masses=0.1 / n)
        segment = length / (n - 1)
        b.add_springs(idx[:-1], idx[1:], 40.0 / segment, damping=0.02)
        b.add_angle_springs(idx[:-2], idx[1:-1], idx[2:], 2.0e-5 / segment, rest_angle=np.pi)
        b.nail(idx[0])
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_force(pd.Drag(0.005))
        self.system = b.build(device=device, precision=precision)
        self.solver = pd.Verlet()
        frame_dt = 1.0 / 60.0
        self.substeps = max(1, math.ceil(frame_dt / (0.8 * self.system.max_stable_dt(self.solver))))
        self.dt = frame_dt / self.substeps
        self.recorder = pd.Recorder(out, self.system, body="rope", overwrite=overwrite) if out else None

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
    parser = pd.examples.create_parser(__doc__, frames=180, out="rope.rrd",
                                       size=48, size_help="particles", min_size=3)
    args = parser.parse_args()
    example = pd.examples.run(
        lambda: Example(size=args.size, device=args.device, out=args.out or None, overwrite=args.force), args)
    s = example.system
    print(f"{s.step_count} steps ({s.time:.3g} s simulated) of {s.particle_count} particles"
          + (f"; wrote {args.out}" if args.out else ""))
