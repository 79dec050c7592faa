"""Viscous drag (Witkin: f_drag = -k_drag v)."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels.forces import drag as kernels
from ..fused import Param, Term
from .base import Force

__all__ = ["Drag"]


class Drag(Force):
    """Linear viscous drag on every particle.

    Args:
        k: Drag coefficient [N s/m] (= [kg/s]); f = -k v.
    """

    name = "drag"
    has_jacobian = True  # df/dv = -k I, df/dx = 0

    def __init__(self, k: float):
        self.k = validate.non_negative(k, "drag coefficient")

    def _bind(self, system):
        self._k = wp.array([self.k], dtype=system.precision.scalar, device=system.device)

    def dissipates(self, system):
        """["drag"] for a drag coefficient k > 0."""
        return ["drag"] if self.k > 0.0 else []

    def damping_bound(self, system):
        return np.full(system.particle_count, self.k)

    def viscous_damping(self, system):
        return np.full(system.particle_count, self.k)

    def apply(self, system, x, v, t, f_out):
        wp.launch(kernels.drag_forces, dim=system.particle_count, inputs=[self._k, x, v, system.scalar(t)],
                  outputs=[f_out], device=system.device)

    def fused_terms(self, system):
        return [Term(kernels.drag_term, (Param("k", wp.array(dtype=system.precision.scalar), self._k),))]

    def jacobian_couplings(self, system):
        return np.zeros((0, 2), dtype=np.int32)  # block diagonal

    def jacobian_terms(self, system):
        k = Param("k", wp.array(dtype=system.precision.scalar), self._k)
        return [Term(kernels.drag_jacobian_product, (k,), kind="jacobian_product"),
                Term(kernels.drag_jacobian_diagonal, (k,), kind="jacobian_diagonal")]

    def add_jacobian_product(self, system, x, v, p, kx, kv, out):
        wp.launch(kernels.drag_jacobian_products, dim=system.particle_count,
                  inputs=[self._k, x, v, p, system.scalar(kx), system.scalar(kv)], outputs=[out], device=system.device)

    def add_jacobian_diagonal(self, system, x, v, kx, kv, out):
        wp.launch(kernels.drag_jacobian_diagonals, dim=system.particle_count,
                  inputs=[self._k, x, v, system.scalar(kx), system.scalar(kv)], outputs=[out], device=system.device)
