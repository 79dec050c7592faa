"""The hanging cloth, and the resolution-independent square cloth that the cloth scenes share.

A cloth is given by its width [m], total mass [kg], stretch modulus Y [N/m], damping ratio and
drag rate [1/s] (see :mod:`particledyn.scenes.material` for why each spring constant follows
from these at any resolution); ``size`` only says how many particles per side model it.
"""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..forces import Drag, Gravity
from ..forces.gravity import GRAVITY
from .material import check_non_negative, check_positive, check_size, relaxation_time

__all__ = ["add_cloth", "pinned_cloth", "hanging_cloth"]


def add_cloth(b: Builder, size: int, *, width: float, total_mass: float, stretch_stiffness: float,
              damping_ratio: float, origin, bend_fraction: float = 0.1, where: str = "cloth") -> np.ndarray:
    """Adds a horizontal square cloth (plane xz) modelled by ``size`` x ``size`` particles.

    Structural and shear springs have ks = ``stretch_stiffness`` (Y) and bend springs (two apart)
    ks = ``bend_fraction`` Y, whatever the spacing h = width / (size - 1); every spring has the
    damping kd = tau ks, tau = 2 zeta sqrt(M / Y) (Kelvin-Voigt); each particle has mass M / size^2.

    Args:
        b: The builder to add to.
        size: Particles per side (>= 2).
        width: Side of the square [m].
        total_mass: M [kg].
        stretch_stiffness: Y [N/m], the lattice's structural ks (2-D stretch modulus).
        damping_ratio: zeta of the cloth's stretch mode (the cloth as one spring Y with mass M).
        origin: Position of particle (0, 0) [m], the corner at -x, -z.
        bend_fraction: Bend springs' ks / Y.
        where: Name for error messages.

    Returns:
        Particle indices, shape [size, size] (rows along +z, columns along +x).
    """
    n = check_size(size, 2, "particles per side", where)
    check_positive(where, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness)
    check_non_negative(where, bend_fraction=bend_fraction)
    tau = relaxation_time(damping_ratio, stretch_stiffness, total_mass, where)
    ks, kb, h = float(stretch_stiffness), bend_fraction * stretch_stiffness, width / (n - 1)
    grid = b.add_cloth_grid(n, n, h, origin=origin, mass=total_mass / (n * n), stiffness=ks, damping=tau * ks,
                            shear=True, shear_stiffness=ks, bend=False)
    if kb > 0 and n > 2:  # bend springs with their own damping tau kb (add_cloth_grid would give them tau ks)
        for a, c in ((grid[:, :-2], grid[:, 2:]), (grid[:-2, :], grid[2:, :])):
            b.add_springs(a.reshape(-1), c.reshape(-1), kb, tau * kb, 2.0 * h)
    return grid


def hanging_cloth(size: int = 20, seed: int = 0, *, width: float = 1.0, total_mass: float = 0.25,
                  stretch_stiffness: float = 200.0, damping_ratio: float = 0.001, drag: float = 0.2,
                  height: float = 1.5) -> Builder:
    """A horizontal square cloth pinned at its two far corners swings down under gravity.

    The cloth is ``width`` [m] on a side at ``height`` [m], its pinned corners at z = -width / 2;
    ``size`` particles per side model it (>= 2): see :func:`add_cloth` for the springs.

    Args:
        size: Particles per side.
        seed: Accepted for the scene registry; the scene has no randomness.
        width: Side [m].
        total_mass: Mass of the cloth [kg].
        stretch_stiffness: 2-D stretch modulus Y [N/m] (structural springs' ks).
        damping_ratio: Damping ratio of the cloth's stretch mode.
        drag: Drag rate [1/s]: each particle has drag k = drag * m.
        height: Initial height [m].
    """
    return pinned_cloth(size, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness,
                        damping_ratio=damping_ratio, drag=drag, height=height, where="hanging_cloth")


def pinned_cloth(size: int, *, width: float, total_mass: float, stretch_stiffness: float, damping_ratio: float,
                 drag: float, height: float, where: str) -> Builder:
    """A horizontal cloth (:func:`add_cloth`) at ``height`` [m], centred on the y axis, pinned at
    its two corners at z = -width / 2, under gravity and drag (rate ``drag`` [1/s])."""
    check_non_negative(where, drag=drag)
    b = Builder()
    grid = add_cloth(b, size, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness,
                     damping_ratio=damping_ratio, origin=(-0.5 * width, height, -0.5 * width), where=where)
    b.nail([grid[0, 0], grid[0, -1]])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(drag * total_mass / grid.size))
    return b
