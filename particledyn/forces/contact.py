"""Cloth self-contact: particles closer than a thickness push apart (``Builder.self_contact``)."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels.forces import self_contact as kernels
from .base import Force

__all__ = ["SelfContact"]


class SelfContact(Force):
    """Particle-particle repulsion f = k (h - |r|) r / |r| for |r| < h (r = x_i - x_j), between
    particles that no spring joins.

    Each particle gathers from the neighbours a ``wp.HashGrid`` finds (rebuilt at every evaluation),
    so there are no atomics and runs repeat bit for bit. It keeps particles (the cloth's vertices)
    a thickness apart; it does not stop an edge or a face of a cloth sparser than its thickness
    from passing between two particles (no vertex-triangle or edge-edge test).

    Args:
        thickness: h [m] (> 0).
        stiffness: k [N/m] (> 0).
        ends: Spring ends [S, 2] whose particle pairs feel no contact.
        particle_count: Particles in the scene.
    """

    name = "self-contact"

    def __init__(self, thickness: float, stiffness: float, ends: np.ndarray, particle_count: int):
        self.thickness = validate.positive(thickness, "self_contact thickness")
        self.stiffness = validate.positive(stiffness, "self_contact stiffness")
        ends = np.asarray(ends, dtype=np.int64).reshape(-1, 2)
        both = np.concatenate([ends, ends[:, ::-1]])
        order = np.lexsort((both[:, 1], both[:, 0]))
        both = both[order]
        self._joined = both[:, 1].astype(np.int32)
        self._joined_start = np.searchsorted(both[:, 0], np.arange(particle_count + 1)).astype(np.int32)

    def _bind(self, system) -> None:
        dev, n = system.device, system.particle_count
        side = int(min(128, max(8, round(2.0 * n ** (1.0 / 3.0)))))  # about 8 cells a particle, at most 128^3
        self._grid = wp.HashGrid(side, side, side, device=dev)
        self._points = wp.empty(n, dtype=wp.vec3f, device=dev)
        self._start = wp.array(self._joined_start, dtype=wp.int32, device=dev)
        self._list = wp.array(self._joined if len(self._joined) else np.zeros(1, np.int32), dtype=wp.int32, device=dev)

    def stiffness_bound(self, system) -> np.ndarray:
        # up to six neighbours within the thickness (a close-packed layer)
        return np.full(system.particle_count, 6.0 * self.stiffness)

    def apply(self, system, x, v, t, f_out) -> None:
        n = system.particle_count
        wp.launch(kernels.positions_f32, dim=n, inputs=[x], outputs=[self._points], device=system.device)
        self._grid.build(self._points, float(self.thickness))
        wp.launch(kernels.self_contact_forces, dim=n,
                  inputs=[wp.uint64(self._grid.id), system.scalar(self.thickness), system.scalar(self.stiffness),
                          self._start, self._list, system.free, x, self._points], outputs=[f_out],
                  device=system.device)
