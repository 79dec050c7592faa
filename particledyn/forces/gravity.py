"""Constant gravity (Witkin: f_grav = m G)."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels.forces import gravity as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force

__all__ = ["Gravity", "GRAVITY"]

#: Standard gravity [m/s^2], y up (the built-in scenes and recordings use it).
GRAVITY = (0.0, -9.81, 0.0)


class Gravity(Force):
    """Uniform gravitational acceleration.

    Args:
        g: Acceleration of gravity [m/s^2], a 3-vector; y is up in the built-in scenes.
    """

    name = "gravity"
    has_jacobian = True  # constant: zero Jacobian, nothing to add

    def __init__(self, g=GRAVITY):
        self.g = validate.vec3(g, "gravity")

    def _bind(self, system):
        self._g = wp.array([self.g], dtype=system.precision.vec3, device=system.device)

    def constant_acceleration(self):
        return self.g

    def particle_terms(self, system):
        return [Term(kernels.gravity_term, (Param("g", wp.array(dtype=system.precision.vec3), self._g),))]

    def jacobian_couplings(self, system):
        return np.zeros((0, 2), dtype=np.int32)  # block diagonal

    def jacobian_terms(self, system):
        return []  # constant: a zero Jacobian

    def potential_energy(self, system, x):
        e = system.scratch_scalars("energy", system.particle_count)
        typed_launch(kernels.gravity_energy, dim=system.particle_count,
                  inputs=[system.mass, system.free, self._g, x], outputs=[e], device=system.device)
        return system.sum(e)
