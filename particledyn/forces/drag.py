"""Viscous drag (Witkin: f_drag = -k_drag v)."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels.forces import drag as kernels
from ..fused import Param, Term
from .base import Force

__all__ = ["Drag", "ViscousForce"]


class ViscousForce(Force):
    """What the forces linear in the velocity share, f = c (w - v) (drag: w = 0; wind: the air's drag):
    the damping bounds and the Jacobian df/dv = -c I, df/dx = 0 (block diagonal). A subclass gives
    ``_coefficient`` (c [N s/m]) and, once bound, ``_c`` (c on the device, an array of 1)."""

    has_jacobian = True
    _coefficient_name = "k"  # the terms' parameter name

    def damping_bound(self, system):
        return np.full(system.particle_count, self._coefficient)

    def viscous_damping(self, system):
        return np.full(system.particle_count, self._coefficient)

    def jacobian_couplings(self, system):
        return np.zeros((0, 2), dtype=np.int32)  # block diagonal

    def jacobian_terms(self, system):
        return self._viscous_terms(system)

    def add_jacobian_product(self, system, x, v, p, kx, kv, out):
        self.accumulate(system, self._viscous_terms(system)[:1], [x, v, p, system.scalar(kx), system.scalar(kv)], out)

    def add_jacobian_diagonal(self, system, x, v, kx, kv, out):
        self.accumulate(system, self._viscous_terms(system)[1:], [x, v, system.scalar(kx), system.scalar(kv)], out)

    def _viscous_terms(self, system) -> list:
        c = Param(self._coefficient_name, wp.array(dtype=system.precision.scalar), self._c)
        return [Term(kernels.drag_jacobian_product, (c,), kind="jacobian_product"),
                Term(kernels.drag_jacobian_diagonal, (c,), kind="jacobian_diagonal")]


class Drag(ViscousForce):
    """Linear viscous drag on every particle.

    Args:
        k: Drag coefficient [N s/m] (= [kg/s]); f = -k v.
    """

    name = "drag"

    def __init__(self, k: float):
        self.k = validate.non_negative(k, "drag coefficient")

    @property
    def _coefficient(self) -> float:
        return self.k

    def _bind(self, system):
        self._c = wp.array([self.k], dtype=system.precision.scalar, device=system.device)

    def dissipates(self, system):
        """["drag"] for a drag coefficient k > 0."""
        return ["drag"] if self.k > 0.0 else []

    def particle_terms(self, system):
        return [Term(kernels.drag_term, (Param("k", wp.array(dtype=system.precision.scalar), self._c),))]
