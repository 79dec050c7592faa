"""Stiff scenes: cloth whose springs are far too stiff for explicit solvers at frame-sized steps."""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..forces import Drag, Gravity

__all__ = ["stiff_cloth"]

GRAVITY = (0.0, -9.81, 0.0)


def stiff_cloth(size: int = 32, seed: int = 0, *, width: float = 0.5, total_mass: float = 0.1,
                stiffness_per_mass: float = 2.0e6, damping_ratio: float = 0.05) -> Builder:
    """A very stiff square cloth (spring stiffness / particle mass >= 1e6) pinned at two corners.

    The cloth, ``width`` [m] on a side, starts horizontal at height 1 m and swings down under
    gravity, pinned at its two far corners; ``size`` particles per side (>= 2). Every spring has
    ks = ``stiffness_per_mass`` * m [N/m] for the particle mass m = total_mass / size^2, so its
    omega_max (about sqrt(24 ks / m) ~ 7e3 rad/s at the default) does not depend on the size, and
    damping kd = 2 ``damping_ratio`` sqrt(ks m) [N s/m]. Explicit solvers need dt of a few
    1e-4 s; implicit Euler runs it at a frame (1/60 s). ``seed`` is accepted for the scene
    registry and unused: the scene has no randomness.
    """
    n = max(2, int(size))
    m = total_mass / (n * n)
    ks = stiffness_per_mass * m
    kd = 2.0 * damping_ratio * np.sqrt(ks * m)
    b = Builder()
    spacing = width / (n - 1)
    grid = b.add_cloth_grid(n, n, spacing, origin=(-0.5 * width, 1.0, -0.5 * width), mass=m,
                            stiffness=ks, damping=kd)
    b.nail([grid[0, 0], grid[0, -1]])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(0.01 * total_mass))
    return b
