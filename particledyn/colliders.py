"""Colliders (Witkin, "Bouncing off the Walls"): the collider protocol and point-plane collisions.

A collider acts in two places, through the system's hooks (so it works with every solver):

- inside ``deriv_eval`` (``apply_contact``): the **contact force**. A particle on the wall, moving
  along it and pushed into it gets F' = F_T: the wall cancels the normal component of the applied
  force;
- after each step (``respond``): **collision detection and response**, from the start of the step.
  A particle within eps of the wall and heading in, (X - P).N < eps and N.V < 0, gets
  V' = V_T - k_r V_N; one that crossed the wall during the step is put where the bounce (or bounces)
  would have taken it, so that none ends a step behind a wall; one at rest on the wall feels
  Coulomb friction over the step, which stops it where it stops and never turns it back.

See docs/collisions.md for the contact model.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import warp as wp

from . import validate
from .binding import Bindable
from .errors import SceneError
from .fused import Param, Term
from .kernels import colliders as kernels
from .kernels.modules import typed_launch

__all__ = ["Collider", "Planes", "PlaneOutline"]


class PlaneOutline(NamedTuple):
    """What to draw for a set of infinite planes (the drawing protocol: ``collider.outline()``).

    Attributes:
        points: A point on each plane [m], shape [plane_count, 3].
        normals: Unit normals, pointing to the side particles are kept on, shape [plane_count, 3].
    """

    points: np.ndarray
    normals: np.ndarray


class Collider(Bindable):
    """A collider object: detects and responds to collisions, and holds particles resting on it.

    Like a :class:`particledyn.Force`, a collider is described by the user (host-side parameters)
    and bound to a system at build time; binding makes a copy that owns the device arrays. The
    system calls it at two points of every step, whatever the solver:

    - :meth:`apply_contact` inside ``deriv_eval``, after every force object has added its forces
      (Witkin's contact force: it may change ``f_out`` of the particles touching it);
    - :meth:`respond` after the solver's update, with the start of the step (``x0``, ``v0`` and the
      applied, non-contact acceleration ``a0``), acting on ``system.x`` / ``system.v``. It works
      from these alone, never from whichever evaluation the solver happened to run last, so the
      response of a step does not depend on the solver's stages; it must not touch ``system._y``.

    :meth:`fused_terms` hands the same physics to the fast path as ``@wp.func`` terms.
    """

    #: Short name used in logs and summaries.
    name = "collider"
    #: Whether the collider's pose reads the time (a moving shape, a user SDF of x and t): in float32
    #: its kernels get the clock in float32, which must resolve a step (``validate.clock_resolution``).
    reads_time = False

    def apply_contact(self, system, x: wp.array, v: wp.array, t: float, f_out: wp.array) -> None:
        """Contact forces at positions ``x`` [m], velocities ``v`` [m/s] and time ``t`` [s]: may change
        ``f_out`` [N] (shape [particle_count] of vec3, holding every force object's forces). None
        by default."""

    def singularity(self, x, v, t: float, dt: float) -> str | None:
        """What a blow-up of a particle last at ``x`` [m] with velocity ``v`` [m/s] at time ``t`` [s],
        in a step of ``dt`` [s], owes to this collider (the watchdog's advice: a user SDF without a
        normal there), or None (the default)."""
        return None

    def respond(self, system, x0: wp.array, v0: wp.array, a0: wp.array, dt: float) -> None:
        """Collision response after a step of ``dt`` [s] that started at positions ``x0`` [m] and
        velocities ``v0`` [m/s] with applied (non-contact) accelerations ``a0`` [m/s^2] (each shape
        [particle_count] of vec3); acts on the system's current state, ``system.x`` and ``system.v``."""
        raise NotImplementedError

    def fused_terms(self, system) -> dict | None:
        """The collider's physics for the fast path: ``{"contact": Term, "respond": Term}`` (either
        may be left out), :class:`particledyn.fused.Term` s of kinds ``"contact"`` and ``"respond"``
        that call the same ``@wp.func`` s as :meth:`apply_contact` and :meth:`respond`; None (the
        default) if the collider has none."""
        return None

    def dissipates(self, system) -> list[str]:
        """What contact takes from the mechanical energy, in words (a run's summary names them):
        "inelastic bounces" where a restitution is < 1, "friction" where a friction is > 0 (the
        collider's ``restitution`` and ``friction`` arrays, where it has them)."""
        words = []
        if np.any(np.asarray(getattr(self, "restitution", 1.0)) < 1.0):
            words.append("inelastic bounces")
        if np.any(np.asarray(getattr(self, "friction", 0.0)) > 0.0):
            words.append("friction")
        return words

    def outline(self) -> list:
        """What to draw (the drawing protocol of recorders and benchmarks): shapes such as
        :class:`PlaneOutline`; none by default."""
        return []


class Planes(Collider):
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

    def __init__(self, *, contact_distance: float = 1.0e-5, contact_speed: float = 1.0e-3, sweeps: int = 8):
        for what, value in (("contact_distance", contact_distance), ("contact_speed", contact_speed)):
            if not validate.is_number(value) or not np.isfinite(value) or value <= 0.0:
                raise SceneError(f"planes: {what} must be finite and > 0, got {value!r}")
        if not validate.is_integer(sweeps) or not 1 <= sweeps <= 2**31 - 1:
            raise SceneError(f"planes: sweeps must be an integer >= 1, got {sweeps!r}")
        self.contact_distance = float(contact_distance)
        self.contact_speed = float(contact_speed)
        #: Passes over the planes after a step: the first responds to every plane a particle is
        #: near; the others follow the bounces that the first put behind another plane (an acute
        #: corner, or a fast particle bouncing between walls several times within a step). A
        #: particle still behind a plane after them is clamped into the planes.
        self.sweeps = int(sweeps)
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
        with np.errstate(over="ignore", under="ignore"):  # (no NumPy warning on the terminal: refused below)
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

    def outline(self) -> list[PlaneOutline]:
        """What to draw (the drawing protocol of recorders and benchmarks): the planes, as one
        :class:`PlaneOutline`."""
        return [PlaneOutline(self.points.copy(), self.normals.copy())]

    # --- the collider protocol --------------------------------------------------------------

    def validate(self, particle_count: int) -> None:
        """Planes refer to no particles; parameters were checked by :meth:`add`."""

    def _bind(self, system) -> None:
        """Holds the planes on the system's device, in its precision."""
        p, dev = system.precision, system.device
        self._points = wp.array(self.points, dtype=p.vec3, device=dev)
        self._normals = wp.array(self.normals, dtype=p.vec3, device=dev)
        self._restitution = wp.array(self.restitution, dtype=p.scalar, device=dev)
        self._friction = wp.array(self.friction, dtype=p.scalar, device=dev)

    def _contact_params(self, system) -> list:
        return [self._points, self._normals, system.scalar(self.contact_distance), system.scalar(self.contact_speed)]

    def _respond_params(self, system) -> list:
        return [self._points, self._normals, self._restitution, self._friction, system.scalar(self.contact_distance),
                system.scalar(self.contact_speed), wp.int32(self.sweeps)]

    def apply_contact(self, system, x: wp.array, v: wp.array, t: float, f_out: wp.array) -> None:
        """Contact force: F' = F_T for particles on a wall, moving along it and pushed into it."""
        if not self.plane_count:
            return
        typed_launch(kernels.plane_contact_forces, dim=system.particle_count,
                  inputs=[*self._contact_params(system), system.free, system.inv_mass, x, v],
                  outputs=[f_out], device=system.device)

    def respond(self, system, x0: wp.array, v0: wp.array, a0: wp.array, dt: float) -> None:
        """Bounces, rest and friction after a step of ``dt`` [s] that started at positions ``x0`` [m]
        and velocities ``v0`` [m/s] with applied (non-contact) accelerations ``a0`` [m/s^2]; acts
        on the system's current state (``system.x``, ``system.v``)."""
        if not self.plane_count:
            return
        typed_launch(kernels.plane_respond, dim=system.particle_count,
                  inputs=[*self._respond_params(system), system.free, x0, v0, a0, system.scalar(dt)],
                  outputs=[system.x, system.v], device=system.device)

    def fused_terms(self, system) -> dict:
        """``{"contact": Term(planes_contact, ...), "respond": Term(planes_respond, ...)}``: the
        functions :meth:`apply_contact` and :meth:`respond` launch, with this collider's arrays and
        values (no terms for a collider without planes)."""
        if not self.plane_count:
            return {}
        p = system.precision
        vecs, scalars = wp.array(dtype=p.vec3), wp.array(dtype=p.scalar)
        points, normals, restitution, friction, eps, eps_v, sweeps = self._respond_params(system)
        shared = (Param("points", vecs, points), Param("normals", vecs, normals))
        tolerances = (Param("eps", p.scalar, eps), Param("eps_v", p.scalar, eps_v))
        return {
            "contact": Term(kernels.planes_contact, shared + tolerances, kind="contact"),
            "respond": Term(kernels.planes_respond,
                            shared + (Param("restitution", scalars, restitution), Param("friction", scalars, friction))
                            + tolerances + (Param("sweeps", wp.int32, sweeps),), kind="respond"),
        }

    def __repr__(self) -> str:
        return f"Planes(plane_count={self.plane_count})"
