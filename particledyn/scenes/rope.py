"""The rope: a rod of springs and angle springs, nailed at one end, that falls and swings."""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..forces import Drag, Gravity
from ..forces.gravity import GRAVITY
from .material import check_non_negative, check_positive, check_size, relaxation_time

__all__ = ["rope"]


def rope(size: int = 48, seed: int = 0, *, length: float = 1.0, total_mass: float = 0.1,
         axial_stiffness: float = 40.0, bending_stiffness: float = 2.0e-5, damping_ratio: float = 0.001,
         drag: float = 0.2, height: float = 1.5) -> Builder:
    """A horizontal rope, nailed at its first particle, falls and swings under gravity.

    ``size`` particles (>= 3) model a rod ``length`` [m] long at ``height`` [m]: springs between
    neighbours and angle springs (rest angle pi, straight) at every inner particle. For a segment
    length s = length / (size - 1) the springs have ks = EA / s and the angle springs k = EI / s,
    so the rod's axial stiffness EA and bending stiffness EI do not depend on ``size``; springs
    and angle springs are damped with kd = tau k, tau = 2 zeta sqrt(M L / EA) (Kelvin-Voigt, see
    :mod:`particledyn.scenes.material`).

    Args:
        size: Particles.
        seed: Accepted for the scene registry; the scene has no randomness.
        length: Rope length L [m].
        total_mass: Rope mass M [kg] (each particle M / size).
        axial_stiffness: EA [N].
        bending_stiffness: EI [N m^2].
        damping_ratio: Damping ratio of the rope's axial mode (the rope as one spring EA / L with mass M).
        drag: Drag rate [1/s]: each particle has drag k = drag * m.
        height: Initial height [m].
    """
    n = check_size(size, 3, "particles", "rope")
    check_positive("rope", length=length, total_mass=total_mass, axial_stiffness=axial_stiffness)
    check_non_negative("rope", bending_stiffness=bending_stiffness, drag=drag)
    tau = relaxation_time(damping_ratio, axial_stiffness / length, total_mass, "rope")
    b = Builder()
    x = np.zeros((n, 3))
    x[:, 0] = np.linspace(0.0, length, n)
    x[:, 1] = height
    m = total_mass / n
    idx = b.add_particles(x, None, m)
    segment = length / (n - 1)
    ks = axial_stiffness / segment
    b.add_springs(idx[:-1], idx[1:], ks, tau * ks)
    kb = bending_stiffness / segment
    b.add_angle_springs(idx[:-2], idx[1:-1], idx[2:], kb, tau * kb, np.pi)
    b.nail(idx[0])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(drag * m))
    return b
