"""Explicit Runge-Kutta solvers on the whole phase-space vector: Euler, Midpoint, RK4."""

from __future__ import annotations

import math

import warp as wp

from ..kernels.solvers import explicit as kernels
from .base import Solver

__all__ = ["Euler", "Midpoint", "RK4"]


def axpy(a: wp.array, b: wp.array, h: float, out: wp.array) -> wp.array:
    """out = a + h b over flat state arrays."""
    wp.launch(kernels.axpy, dim=out.size, inputs=[a, b, out.dtype(h)], outputs=[out], device=out.device)
    return out


class Euler(Solver):
    """Explicit Euler: y1 = y0 + h f(y0, t). Order 1; unstable on undamped springs."""

    name = "euler"
    order = 1
    evals_per_step = 1
    stability_limit = 0.0

    def advance(self, system, dt):
        y, y1 = self.buffers(system, 2)
        system.get_state(y)
        k1 = system.deriv_eval(y, system.time)
        system.set_state(axpy(y, k1, dt, y1))


class Midpoint(Solver):
    """Explicit midpoint (RK2): y1 = y0 + h f(y0 + h/2 f(y0, t), t + h/2). Order 2."""

    name = "midpoint"
    order = 2
    evals_per_step = 2
    stability_limit = 0.0

    def advance(self, system, dt):
        y, tmp, k = self.buffers(system, 3)
        t = system.time
        system.get_state(y)
        system.deriv_eval(y, t, out=k)
        axpy(y, k, 0.5 * dt, tmp)
        system.deriv_eval(tmp, t + 0.5 * dt, out=k)
        system.set_state(axpy(y, k, dt, tmp))


class RK4(Solver):
    """Classical fourth-order Runge-Kutta. Order 4; stable for omega dt < 2 sqrt(2)."""

    name = "rk4"
    order = 4
    evals_per_step = 4
    stability_limit = 2.0 * math.sqrt(2.0)
    damping_limit = 2.785  # RK4's stability region on the negative real axis

    def advance(self, system, dt):
        y, tmp, k1, k2, k3, k4 = self.buffers(system, 6)
        t, h = system.time, dt
        system.get_state(y)
        system.deriv_eval(y, t, out=k1)
        system.deriv_eval(axpy(y, k1, 0.5 * h, tmp), t + 0.5 * h, out=k2)
        system.deriv_eval(axpy(y, k2, 0.5 * h, tmp), t + 0.5 * h, out=k3)
        system.deriv_eval(axpy(y, k3, h, tmp), t + h, out=k4)
        wp.launch(kernels.rk4_combine, dim=y.size, inputs=[y, k1, k2, k3, k4, y.dtype(h)], outputs=[tmp],
                  device=y.device)
        system.set_state(tmp)
