"""Built-in scenes with colliders ("Bouncing off the Walls"): a cloth dropped onto the floor, and
balls bouncing in a box made of planes.

Each is a function ``(size, seed) -> Builder``; physical sizes and total masses stay fixed as the
size grows. No Python loops over particles or springs: everything is built from NumPy arrays.
"""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..forces import Drag, Gravity

__all__ = ["cloth_drop", "bouncing_balls"]

GRAVITY = (0.0, -9.81, 0.0)


def cloth_drop(size: int = 20, seed: int = 0, *, width: float = 1.0, total_mass: float = 0.25,
               stiffness: float = 200.0, damping: float = 0.02, friction: float = 0.5) -> Builder:
    """A square cloth dropped onto the floor beside a 20-degree ramp: it lands on both and folds.

    The cloth, ``width`` [m] on a side and ``size`` particles per side (>= 2), starts horizontal
    about 0.6 m up (the seed shifts it by up to 5 cm), its right part over a ramp that rises from
    the floor at x = 0. Floor and ramp are planes with restitution 0.1 and Coulomb ``friction``.
    """
    n = max(2, int(size))
    rng = np.random.default_rng(seed)
    shift = rng.uniform(-0.05, 0.05, size=3)
    b = Builder()
    origin = np.array([-0.5 * width, 0.6, -0.5 * width]) + shift
    b.add_cloth_grid(n, n, width / (n - 1), origin=origin, mass=total_mass / (n * n), stiffness=stiffness,
                     damping=damping, bend_stiffness=0.1 * stiffness)
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(0.02 * total_mass))
    ramp = np.radians(20.0)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.1, friction=friction)
    b.add_plane((0.0, 0.0, 0.0), (-np.sin(ramp), np.cos(ramp), 0.0), restitution=0.1, friction=friction)
    return b


def bouncing_balls(size: int = 64, seed: int = 0, *, extent: float = 2.0, speed: float = 3.0,
                   restitution: float = 0.8, friction: float = 0.1) -> Builder:
    """``size`` balls (point masses) thrown about in a closed box of six planes, under gravity.

    The box is ``extent`` [m] on a side with its floor at y = 0. Balls start at seeded random
    places inside it with random velocities of about ``speed`` [m/s] and masses of 0.5-2 kg; the
    walls have restitution ``restitution`` and Coulomb ``friction``, so the balls settle on the floor.
    """
    n = max(1, int(size))
    rng = np.random.default_rng(seed)
    h = 0.5 * extent
    lo, hi = np.array([-h, 0.0, -h]), np.array([h, extent, h])
    x = rng.uniform(lo + 0.05 * extent, hi - 0.05 * extent, size=(n, 3))
    v = rng.normal(0.0, speed / np.sqrt(3.0), size=(n, 3))
    b = Builder()
    b.add_particles(x, v, rng.uniform(0.5, 2.0, size=n))
    b.add_force(Gravity(GRAVITY))
    for axis in range(3):
        normal = np.zeros(3)
        normal[axis] = 1.0
        b.add_plane(lo, normal, restitution=restitution, friction=friction)
        b.add_plane(hi, -normal, restitution=restitution, friction=friction)
    return b
