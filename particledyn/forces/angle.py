"""Angle springs: an n-ary force over particle triples (a, b, c), b the vertex."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels.forces import angle as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force, Incidence

__all__ = ["AngleSprings", "angles_of"]


def angles_of(positions: np.ndarray, elems: np.ndarray) -> np.ndarray:
    """Angle [rad] at b between (a - b) and (c - b), for elements of shape [count, 3]."""
    u = positions[elems[:, 0]] - positions[elems[:, 1]]
    w = positions[elems[:, 2]] - positions[elems[:, 1]]
    return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))


class AngleSprings(Force):
    """Springs on the angle at the middle particle of each triple (bending of ropes and hair).

    E = 1/2 k (theta - theta0)^2,  f = -(k (theta - theta0) + kd dtheta/dt) grad theta.

    Args:
        elems: Particle indices (a, b, c), shape [count, 3]; b is the vertex.
        stiffness: k [N m/rad], shape [count].
        damping: kd [N m s/rad], shape [count].
        rest_angle: theta0 [rad] in [0, pi], shape [count].
    """

    name = "angle_springs"
    #: The fast path's term per device kind: "scatter" (each element once, added to its three
    #: particles: the CPU) or "gather" (per particle over its elements: no atomics, for GPUs).
    layouts = {"cpu": "scatter", "cuda": "gather"}

    def __init__(self, elems, stiffness, damping, rest_angle):
        self.elems, self.k, self.kd, self.rest_angle = validate.element_table(
            "angle springs", "elems", elems, 3, stiffness=stiffness, damping=damping, rest_angle=rest_angle)
        self._lengths = None

    @property
    def count(self) -> int:
        return len(self.elems)

    def segments(self) -> np.ndarray:
        """Particle index pairs to draw as lines (the drawing protocol): both arms (a, b) and (b, c)
        of each angle, shape [2 count, 2]."""
        return np.concatenate([self.elems[:, [0, 1]], self.elems[:, [1, 2]]])

    def validate(self, particle_count):
        validate.elements(self.elems, particle_count, "angle spring")
        validate.each(self.k, "angle spring", "stiffness")
        validate.each(self.kd, "angle spring", "damping")
        validate.each(self.rest_angle, "angle spring", "rest angle", maximum=np.pi)

    def _bind(self, system):
        p, dev = system.precision, system.device
        self._elems = wp.array(self.elems, dtype=wp.vec3i, device=dev)
        self._k = wp.array(self.k, dtype=p.scalar, device=dev)
        self._kd = wp.array(self.kd, dtype=p.scalar, device=dev)
        self._theta0 = wp.array(self.rest_angle, dtype=p.scalar, device=dev)
        self._slot_f = wp.empty(3 * self.count, dtype=p.vec3, device=dev)
        self.incidence = Incidence(self.elems, system.particle_count, dev)
        x = system.positions()
        self._arm = np.minimum(np.linalg.norm(x[self.elems[:, 0]] - x[self.elems[:, 1]], axis=1),
                               np.linalg.norm(x[self.elems[:, 2]] - x[self.elems[:, 1]], axis=1))

    def apply(self, system, x, v, t, f_out):
        typed_launch(kernels.angle_forces, dim=self.count,
                  inputs=[self._elems, self._k, self._kd, self._theta0, x, v],
                  outputs=[self._slot_f], device=system.device)
        self.incidence.gather(system, self._slot_f, f_out)

    def fused_terms(self, system):
        p = system.precision
        params = (Param("elems", wp.array(dtype=wp.vec3i), self._elems), Param("k", wp.array(dtype=p.scalar), self._k),
                  Param("kd", wp.array(dtype=p.scalar), self._kd),
                  Param("theta0", wp.array(dtype=p.scalar), self._theta0))
        if self.layouts["cpu" if system.device.is_cpu else "cuda"] == "scatter":  # each element once
            return [Term(kernels.angle_scatter, params, kind="scatter", count=self.count)]
        ints = wp.array(dtype=wp.int32)
        return [Term(kernels.angle_gather, (Param("offsets", ints, self.incidence.offsets),
                                            Param("slots", ints, self.incidence.slots), *params))]

    def potential_energy(self, system, x):
        e = system.scratch_scalars("angle_energy", self.count)
        typed_launch(kernels.angle_energy, dim=self.count, inputs=[self._elems, self._k, self._theta0, x],
                  outputs=[e], device=system.device)
        return system.sum(e)

    def dissipates(self, system):
        """["angle-spring damping"] where any angle spring has damping kd > 0."""
        return ["angle-spring damping"] if np.any(self.kd > 0.0) else []

    def damping_bound(self, system):
        # Linearized as stiffness_bound: a torque damper kd acts like a linear damper kd / arm^2 on
        # the end particles, and on the vertex with up to twice that (Gershgorin row sums, 2x)
        n = system.particle_count
        cd = self.kd / np.maximum(self._arm, 1e-12) ** 2
        e = self.elems
        return 2.0 * (np.bincount(e[:, 0], weights=cd, minlength=n) + np.bincount(e[:, 2], weights=cd, minlength=n)
                      + np.bincount(e[:, 1], weights=4.0 * cd, minlength=n))

    def stiffness_damping_ratio(self, system):
        elastic = self.k > 0.0
        return float(np.min(self.kd[elastic] / self.k[elastic])) if elastic.any() else None

    def stiffness_bound(self, system):
        # Linearized: a torque spring k acts like a linear spring k / arm^2 on the end particles,
        # and on the vertex with up to twice that.
        n = system.particle_count
        ke = self.k / np.maximum(self._arm, 1e-12) ** 2
        e = self.elems
        return (np.bincount(e[:, 0], weights=ke, minlength=n) + np.bincount(e[:, 2], weights=ke, minlength=n)
                + np.bincount(e[:, 1], weights=4.0 * ke, minlength=n))
