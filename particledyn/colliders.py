"""Colliders (Witkin, "Bouncing off the Walls"): simple point-plane collisions and contact.

A collider acts in two places, through the system's hooks (so it works with every solver):

- inside ``deriv_eval`` (``apply_contact``): the **contact force**. A particle on the wall, moving
  along it and pushed into it gets F' = F_T: the wall cancels the normal component of the applied
  force (plus Coulomb friction);
- after each step (``respond``): **collision detection and response**. A particle within eps of
  the wall and heading in, (X - P).N < eps and N.V < 0, gets V' = V_T - k_r V_N; one that crossed
  the wall during the step is put where the bounce would have taken it, so that none ends a step
  behind a wall.

See docs/collisions.md for the contact model.
"""

from __future__ import annotations

import copy

import numpy as np
import warp as wp

from . import validate
from .errors import SceneError
from .kernels import colliders as kernels

__all__ = ["Planes"]


class Planes:
    """Infinite planes that particles bounce off and rest on, all planes in one set of arrays.

    Plane k is a point P_k [m] and a unit normal N_k; particles are kept on the side the normal
    points to, (X - P_k) . N_k >= 0. ``Builder.add_plane`` creates one ``Planes`` collider on its
    first call and adds later planes to it.

    Args:
        contact_distance: eps [m]: a particle closer to a wall than this is "on the wall".
        contact_speed: eps_v [m/s]: a normal speed below this is "moving along the wall"; a
            particle that is on the wall, moving along it and pushed into it rests on it.
    """

    name = "planes"
    #: Passes over the planes after a step: the first responds to every plane a particle is near;
    #: the others re-project particles that a later plane's correction put behind an earlier
    #: plane (an acute corner between two planes).
    sweeps = 4

    def __init__(self, *, contact_distance: float = 1.0e-5, contact_speed: float = 1.0e-3):
        for what, value in (("contact_distance", contact_distance), ("contact_speed", contact_speed)):
            if not np.isfinite(value) or value <= 0.0:
                raise SceneError(f"planes: {what} must be finite and > 0, got {value!r}")
        self.contact_distance = float(contact_distance)
        self.contact_speed = float(contact_speed)
        #: Points on the planes [m], shape [plane_count, 3].
        self.points = np.zeros((0, 3))
        #: Unit normals, shape [plane_count, 3].
        self.normals = np.zeros((0, 3))
        #: Restitution k_r of each plane, shape [plane_count].
        self.restitution = np.zeros(0)
        #: Coulomb friction coefficient mu of each plane, shape [plane_count].
        self.friction = np.zeros(0)

    @property
    def plane_count(self) -> int:
        return len(self.points)

    def add(self, point, normal, restitution: float = 0.5, friction: float = 0.0) -> int:
        """Adds a plane through ``point`` [m] with ``normal`` (any length > 0); returns its index.

        Args:
            restitution: k_r in [0, 1]: the fraction of normal velocity kept by a bounce.
            friction: Coulomb coefficient mu >= 0 (kinetic while sliding, static when at rest).

        Raises:
            SceneError: naming the plane, for a non-finite point, a zero or non-finite normal,
                restitution outside [0, 1] or a negative friction.
        """
        k = self.plane_count
        p = validate.vec3(point, f"plane {k}: point")
        nrm = validate.vec3(normal, f"plane {k}: normal", nonzero=True)
        length = float(np.linalg.norm(nrm))
        if not (np.isfinite(length) and length > 0.0):  # components near float64's limits
            raise SceneError(f"plane {k}: normal must have a finite, non-zero length, got {normal!r}")
        e = validate.scalar(restitution, f"plane {k}: restitution", minimum=0.0, maximum=1.0)
        mu = validate.non_negative(friction, f"plane {k}: friction")
        self.points = np.vstack([self.points, p])
        self.normals = np.vstack([self.normals, nrm / length])
        self.restitution = np.append(self.restitution, e)
        self.friction = np.append(self.friction, mu)
        return k

    # --- the collider protocol --------------------------------------------------------------

    def validate(self, particle_count: int) -> None:
        """Planes refer to no particles; parameters were checked by :meth:`add`."""

    def bind(self, system) -> "Planes":
        """Returns a copy holding the planes on the system's device, in its precision."""
        bound = copy.copy(self)
        p, dev = system.precision, system.device
        bound._points = wp.array(self.points, dtype=p.vec3, device=dev)
        bound._normals = wp.array(self.normals, dtype=p.vec3, device=dev)
        bound._restitution = wp.array(self.restitution, dtype=p.scalar, device=dev)
        bound._friction = wp.array(self.friction, dtype=p.scalar, device=dev)
        return bound

    def apply_contact(self, system, x: wp.array, v: wp.array, t: float, f_out: wp.array) -> None:
        """Contact force: F' = F_T (plus friction) for particles on a wall, moving along it, pushed in."""
        if not self.plane_count:
            return
        wp.launch(kernels.plane_contact_forces, dim=system.particle_count,
                  inputs=[self._points, self._normals, self._friction, system.scalar(self.contact_distance),
                          system.scalar(self.contact_speed), system.free, system.inv_mass, x, v],
                  outputs=[f_out], device=system.device)

    def respond(self, system, x0: wp.array, v0: wp.array, a0: wp.array, dt: float) -> None:
        """Collision response after a step of ``dt`` [s] that started at positions ``x0`` [m] and
        velocities ``v0`` [m/s] with applied (non-contact) accelerations ``a0`` [m/s^2]; acts on the
        system's current state (``system.x``, ``system.v``)."""
        if not self.plane_count:
            return
        wp.launch(kernels.plane_respond, dim=system.particle_count,
                  inputs=[self._points, self._normals, self._restitution, self._friction,
                          system.scalar(self.contact_distance), system.scalar(self.contact_speed), self.sweeps,
                          system.free, x0, a0, system.scalar(dt)],
                  outputs=[system.x, system.v], device=system.device)

    def __repr__(self) -> str:
        return f"Planes(plane_count={self.plane_count})"
