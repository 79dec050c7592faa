"""Bouncing balls: point masses thrown about in a box of five planes (a floor and four walls).

    python examples/bouncing_balls.py --out bouncing_balls.rrd

With restitution k_r < 1 each bounce keeps a fraction k_r of the normal speed, so the balls
lose energy at every bounce and come to rest on the floor (apex heights fall as k_r^(2k)).
"""


import numpy as np

import particledyn as pd


class Example:
    def __init__(self, size: int = 64, device=None, precision: str = "float32", out: str | None = None,
                 overwrite: bool = False, seed: int = 0):
        rng = np.random.default_rng(seed)
        h = 0.5  # half the box's width [m]
        x = rng.uniform([-h + 0.05, 0.3, -h + 0.05], [h - 0.05, 1.5, h - 0.05], size=(size, 3))
        v = rng.normal(0.0, 1.5, size=(size, 3))
        b = pd.Builder()
        b.add_particles(x, v, masses=rng.uniform(0.05, 0.2, size=size))
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.8, friction=0.1)
        for normal in ((1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)):
            b.add_plane(-h * np.array(normal, dtype=float), normal, restitution=0.9)
        self.system = b.build(device=device, precision=precision)
        self.solver = pd.SymplecticEuler()
        self.substeps, self.dt = 16, 1.0 / 60.0 / 16  # no springs: dt is set by how fine the bounces are
        self.recorder = pd.Recorder(out, self.system, body="balls", overwrite=overwrite) if out else None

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
    parser = pd.examples.create_parser(__doc__, frames=240, out="bouncing_balls.rrd",
                                       size=64, size_help="balls", min_size=1)
    parser.add_argument("--seed", type=pd.examples.at_least(0, "--seed"), default=0, help="random seed of positions and velocities (>= 0)")
    args = parser.parse_args()
    example = pd.examples.run(
        lambda: Example(size=args.size, device=args.device, out=args.out or None, overwrite=args.force,
                        seed=args.seed), args)
    s = example.system
    print(f"{s.step_count} steps ({s.time:.3g} s simulated) of {s.particle_count} balls; kinetic energy "
          f"{s.kinetic_energy():.4g} J" + (f"; wrote {args.out}" if args.out else ""))
