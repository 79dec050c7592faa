"""The mouse spring of Witkin's "Basic 2-D Interaction" slide (Drag).

A damped zero-rest-length spring from one particle to the cursor point. The grabbed particle,
the cursor and the spring constants live in small device arrays, so grabbing, moving the cursor
and letting go are array writes between steps: no rebuild and no recompile.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..errors import SceneError
from ..kernels.forces import mouse as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force

__all__ = ["MouseSpring"]


class MouseSpring(Force):
    """f_p = -ks (x_p - c) - kd v_p on the grabbed particle p, toward the cursor c; nothing when released.

    Args:
        stiffness: ks [N/m]. damping: kd [N s/m] (on the particle's velocity).

    The bound copy (in ``system.forces``) is driven with :meth:`grab`, :meth:`move` and
    :meth:`release`; its host-side ``particle`` (-1 when released) and ``target`` carry over when
    a system is rebuilt from it. An edit is an array write that the steps (and their captured graphs)
    read; call ``system.mark_changed()`` after it where nothing cached from the steps before it may be
    reused (Verlet's and RK45's last derivative, BDF2's history, the stability bounds), as the
    interactive sandbox does.
    """

    name = "mouse-spring"

    def __init__(self, stiffness: float = 50.0, damping: float = 2.0):
        self.stiffness = validate.non_negative(stiffness, "mouse spring stiffness")
        self.damping = validate.non_negative(damping, "mouse spring damping")
        #: Grabbed particle index, -1 when released.
        self.particle = -1
        #: Cursor position [m], a 3-vector.
        self.target = np.zeros(3)
        self._count = None

    @property
    def active(self) -> bool:
        return self.particle >= 0

    def validate(self, particle_count):
        if self.particle >= particle_count:
            raise SceneError(f"mouse spring holds particle {self.particle}, but there are only "
                             f"{particle_count} particles")

    def _bind(self, system):
        p, dev = system.precision, system.device
        self._count = system.particle_count
        self._particle = wp.array([self.particle], dtype=wp.int32, device=dev)
        self._target = wp.array([self.target], dtype=p.vec3, device=dev)
        self._ks_kd = wp.array([self.stiffness, self.damping], dtype=p.scalar, device=dev)
        self._vec3_dtype = p.np_dtype
        self._precision = p
        self._system = system  # (its blowup_limit, read at each grab and move)

    # --- edits between steps (bound copy only) ---------------------------------------------------

    def grab(self, i: int, target) -> None:
        """Attaches the spring to particle ``i`` with the cursor at ``target`` [m]."""
        if self._count is None:
            raise SceneError("mouse spring: grab needs the bound copy from system.forces")
        i = int(validate.indices(validate.count(i, "mouse spring: grab"), "mouse spring: grab", self._count)[0])
        c = self._checked(target)  # before anything changes
        self.particle = i
        self._particle.assign(np.array([i], dtype=np.int32))
        self.move(c)

    def move(self, target) -> None:
        """Moves the cursor end of the spring to ``target`` [m] (a 3-vector)."""
        c = self._checked(target)
        self.target = c
        if self._count is not None:  # (the unbound object keeps it for the systems built from it)
            self._target.assign(c.reshape(1, 3).astype(self._vec3_dtype))

    def _checked(self, target) -> np.ndarray:
        """``target`` as a finite 3-vector that the system's precision holds (1e39 is inf in float32) and
        within the system's ``blowup_limit`` (a cursor 1e30 m away blew up at the first step, the error
        advising a smaller dt)."""
        c = validate.vec3(target, "mouse spring target")
        if self._count is not None:
            validate.in_range(c, self._precision, None, "mouse spring target")
            limit = self._system.blowup_limit
            far = next((float(x) for x in c if not abs(x) <= limit), None)
            if far is not None:  # the particle is pulled there: the watchdog would take it for a blow-up
                raise SceneError(f"mouse spring target {far:g} is beyond system.blowup_limit = {limit:g} (a particle "
                                 f"pulled there counts as a blow-up): keep the cursor within it or raise "
                                 f"system.blowup_limit")
        return c

    def release(self) -> None:
        """Lets go: the spring adds no force (and no kernel is launched) until the next grab."""
        self.particle = -1
        if self._count is not None:
            self._particle.assign(np.array([-1], dtype=np.int32))

    # --- the force -------------------------------------------------------------------------------

    def apply(self, system, x, v, t, f_out):
        if self.particle < 0:
            return
        typed_launch(kernels.mouse_spring_force, dim=1, inputs=[self._particle, self._target, self._ks_kd, x, v],
                  outputs=[f_out], device=system.device)

    def fused_terms(self, system):
        p = system.precision
        params = (Param("particle", wp.array(dtype=wp.int32), self._particle),
                  Param("target", wp.array(dtype=p.vec3), self._target),
                  Param("ks_kd", wp.array(dtype=p.scalar), self._ks_kd))
        return [Term(kernels.mouse_term, params)]  # a particle term everywhere: in force order on the CPU too

    def potential_energy(self, system, x):
        if self.particle < 0:
            return 0.0
        d = x[self.particle : self.particle + 1].numpy()[0].astype(np.float64) - self.target
        return 0.5 * self.stiffness * float(d @ d)

    def stiffness_damping_ratio(self, system):
        return self.damping / self.stiffness if self.particle >= 0 and self.stiffness > 0.0 else None

    def stiffness_bound(self, system):
        s = np.zeros(system.particle_count)
        if self.particle >= 0:
            s[self.particle] = self.stiffness
        return s
