"""Scenes with colliders ("Bouncing off the Walls"): a cloth dropped onto the floor beside a
ramp, and balls bouncing in a box made of planes."""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..forces import Drag, Gravity
from ..forces.gravity import GRAVITY
from .cloth import add_cloth
from .material import check_non_negative, check_positive, check_size

__all__ = ["cloth_drop", "bouncing_balls"]


def cloth_drop(size: int = 20, seed: int = 0, *, width: float = 1.0, total_mass: float = 0.25,
               stretch_stiffness: float = 200.0, damping_ratio: float = 0.001, drag: float = 0.2,
               friction: float = 0.5) -> Builder:
    """A square cloth dropped onto the floor beside a 20-degree ramp lands on both and folds.

    The cloth (``size`` particles per side, >= 2; springs as in
    :func:`particledyn.scenes.cloth.add_cloth`) starts horizontal about 0.6 m up (the seed
    shifts it by up to 5 cm), its right part over a ramp that rises from the floor at x = 0.
    Floor and ramp are planes with restitution 0.1 and Coulomb ``friction``.

    Args:
        size: Particles per side.
        seed: Seed of the starting shift.
        width: Side [m].
        total_mass: Mass of the cloth [kg].
        stretch_stiffness: 2-D stretch modulus Y [N/m].
        damping_ratio: Damping ratio of the cloth's stretch mode.
        drag: Drag rate [1/s]: each particle has drag k = drag * m.
        friction: Coulomb friction coefficient of floor and ramp.
    """
    check_non_negative("cloth_drop", drag=drag, friction=friction)
    rng = np.random.default_rng(seed)
    shift = rng.uniform(-0.05, 0.05, size=3)
    b = Builder()
    origin = np.array([-0.5 * width, 0.6, -0.5 * width]) + shift
    grid = add_cloth(b, size, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness,
                     damping_ratio=damping_ratio, origin=origin, where="cloth_drop")
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(drag * total_mass / grid.size))
    ramp = np.radians(20.0)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.1, friction=friction)
    b.add_plane((0.0, 0.0, 0.0), (-np.sin(ramp), np.cos(ramp), 0.0), restitution=0.1, friction=friction)
    return b


def bouncing_balls(size: int = 64, seed: int = 0, *, extent: float = 2.0, speed: float = 3.0,
                   restitution: float = 0.8, friction: float = 0.1) -> Builder:
    """Balls (point masses) thrown about in a closed box of six planes settle on its floor.

    ``size`` balls (>= 1) start at seeded random places inside a box ``extent`` [m] on a side
    (floor at y = 0) with random velocities of about ``speed`` [m/s] and masses of 0.5-2 kg,
    under gravity; the walls have restitution ``restitution`` and Coulomb ``friction``. There are
    no springs: ``size`` counts balls, it does not refine anything.

    Args:
        size: Number of balls.
        seed: Seed of the balls' places, velocities and masses.
        extent: Side of the box [m].
        speed: RMS speed of the balls at the start [m/s].
        restitution: Walls' coefficient of restitution.
        friction: Walls' Coulomb friction coefficient.
    """
    n = check_size(size, 1, "balls", "bouncing_balls")
    check_positive("bouncing_balls", extent=extent)
    check_non_negative("bouncing_balls", speed=speed)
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
