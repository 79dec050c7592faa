"""The stiff cloth: a cloth whose springs are far too stiff for explicit solvers at frame-sized steps."""

from __future__ import annotations

from ..builder import Builder
from .cloth import pinned_cloth

__all__ = ["stiff_cloth"]


def stiff_cloth(size: int = 16, seed: int = 0, *, width: float = 0.5, total_mass: float = 0.1,
                stretch_stiffness: float = 6250.0, damping_ratio: float = 0.005, drag: float = 0.5,
                height: float = 1.0) -> Builder:
    """A very stiff square cloth pinned at two corners swings down under gravity.

    The cloth, ``width`` [m] on a side at ``height`` [m], is pinned at its two far corners;
    ``size`` particles per side (>= 2) model it, with the springs of
    :func:`particledyn.scenes.cloth.add_cloth`. Its stretch modulus Y = 6250 N/m (31 times the
    hanging cloth's, on half the width and less mass) makes spring stiffness / particle mass
    = Y size^2 / M: 4e6 at size 8 and 1.6e7 at the default 16, where omega_max ~ 1.6e4 rad/s
    and explicit solvers need dt below about 1e-4 s; implicit Euler runs it at a frame (1/60 s).

    Args:
        size: Particles per side.
        seed: Accepted for the scene registry; the scene has no randomness.
        width: Side [m].
        total_mass: Mass of the cloth [kg].
        stretch_stiffness: 2-D stretch modulus Y [N/m].
        damping_ratio: Damping ratio of the cloth's stretch mode.
        drag: Drag rate [1/s]: each particle has drag k = drag * m.
        height: Initial height [m].
    """
    return pinned_cloth(size, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness,
                        damping_ratio=damping_ratio, drag=drag, height=height, where="stiff_cloth")
