"""Symplectic solvers that use the [x, v] split of the state: symplectic Euler and velocity Verlet."""

from __future__ import annotations

import warp as wp

from ..kernels.solvers import symplectic as kernels
from .base import Solver

__all__ = ["SymplecticEuler", "Verlet"]


def _halves(a: wp.array) -> tuple[wp.array, wp.array]:
    """(x, v) halves of a flat state [x_0 .. x_{n-1}, v_0 .. v_{n-1}] (views, no copy)."""
    half = a.size // 2
    return a[:half], a[half:]


def _kick(v: wp.array, vdot: wp.array, h: float) -> None:
    wp.launch(kernels.kick, dim=v.size, inputs=[vdot, v.dtype(h)], outputs=[v], device=v.device)


def _drift(x: wp.array, v: wp.array, h: float) -> None:
    wp.launch(kernels.drift, dim=x.size, inputs=[v, x.dtype(h)], outputs=[x], device=x.device)


class SymplecticEuler(Solver):
    """Semi-implicit Euler: v1 = v0 + h f(x0, v0)/m; x1 = x0 + h v1. Order 1; stable for omega dt < 2."""

    name = "symplectic-euler"
    order = 1
    evals_per_step = 1
    stability_limit = 2.0

    def advance(self, system, dt):
        (y,) = self.buffers(system, 1)
        system.get_state(y)
        d = system.deriv_eval(y, system.time)
        x, v = _halves(y)
        wp.launch(kernels.kick_drift, dim=v.size, inputs=[_halves(d)[1], y.dtype(dt)], outputs=[x, v], device=y.device)
        system.set_state(y)


class Verlet(Solver):
    """Velocity Verlet (kick-drift-kick). Order 2; stable for omega dt < 2; one deriv_eval per step.

    The acceleration at the end of a step is reused at the start of the next one while nothing
    else changed the state. Velocity-dependent forces are evaluated at the end of the step at the
    predicted velocity v_half + h/2 a0, which keeps the method second order with damping.
    """

    name = "verlet"
    order = 2
    evals_per_step = 1
    stability_limit = 2.0

    def __init__(self):
        super().__init__()
        self._cache = None  # (system id, state_version, time) for which buffer `a` holds vdot

    def advance(self, system, dt):
        y, pred, a = self.buffers(system, 3)
        t = system.time
        system.get_state(y)
        if self._cache != (id(system), system.state_version, t):
            system.deriv_eval(y, t, out=a)
        x, v = _halves(y)
        _, a_v = _halves(a)
        _kick(v, a_v, 0.5 * dt)                  # v_half
        _drift(x, v, dt)                          # x1
        wp.copy(pred, y)
        _kick(_halves(pred)[1], a_v, 0.5 * dt)    # predicted v1 for velocity-dependent forces
        system.deriv_eval(pred, t + dt, out=a)
        _kick(v, a_v, 0.5 * dt)                   # v1
        system.set_state(y)
        self._cache = (id(system), system.state_version, t + dt)
