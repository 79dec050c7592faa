"""Symplectic solvers that use the [x, v] split of the state: symplectic Euler and velocity Verlet."""

from __future__ import annotations

import warp as wp

from .. import validate
from ..kernels.solvers import symplectic as kernels
from ..kernels.solvers.explicit import axpy
from ..kernels.fused import cached_kernel
from ..kernels.modules import typed_launch
from .base import FusedStep, Solver
from .stability import symplectic_max_stable_dt

__all__ = ["SymplecticEuler", "Verlet"]


def _halves(a: wp.array) -> tuple[wp.array, wp.array]:
    """(x, v) halves of a flat state [x_0 .. x_{n-1}, v_0 .. v_{n-1}] (views, no copy)."""
    half = a.size // 2
    return a[:half], a[half:]


def _kick(v: wp.array, vdot: wp.array, h: float) -> None:
    typed_launch(axpy, dim=v.size, inputs=[v, vdot, v.dtype(h)], outputs=[v], device=v.device)  # v += h vdot


def _drift(x: wp.array, v: wp.array, h: float) -> None:
    typed_launch(axpy, dim=x.size, inputs=[x, v, x.dtype(h)], outputs=[x], device=x.device)  # x += h v


class _Symplectic(Solver):
    stability_limit = 2.0

    def max_stable_dt(self, system) -> float:
        return symplectic_max_stable_dt(self.stability_limit, system.omega_max(), system.damping_rate_max(),
                                        self.damping_limit)


class SymplecticEuler(_Symplectic):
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
        typed_launch(kernels.kick_drift, dim=v.size, inputs=[_halves(d)[1], y.dtype(dt), y.dtype(dt)], outputs=[x, v],
                     device=y.device)
        system.set_state(y)

    def fused_step(self, stepper):
        return _FusedSymplecticEuler(stepper)


class Verlet(_Symplectic):
    """Velocity Verlet (kick-drift-kick). Order 2; stable for omega dt < 2; one deriv_eval per step.

    The acceleration at the end of a step is reused at the start of the next one while nothing
    else changed the state. Velocity-dependent forces are evaluated at the end of the step at the
    predicted velocity v_half + h/2 a0, which keeps the method second order with damping.
    """

    name = "verlet"
    order = 2
    evals_per_step = 1
    stability_limit = 2.0
    # On v' = -c v the reused end-of-step acceleration (taken at the predicted velocity) makes the
    # step map's trace 1 - 1.5 h c and determinant -h c / 2: stable for h c < 1, not 2.
    damping_limit = 1.0

    @validate.keywords()
    def __init__(self):
        super().__init__()
        # The acceleration that starts the next step, shared by the reference step and the fast
        # path (so that mixing them, or changing dt, reuses it as one loop would):
        # (key, vec3 array [particle_count]); key = (system uid, state_version, time, step_count).
        self._accel = None

    @staticmethod
    def _key(system):
        return (system.uid, system.state_version, system.time, system.step_count)

    def cached_acceleration(self, system):
        """The end-of-step acceleration of the last step if it still starts this one, else None."""
        if self._accel is not None and self._accel[0] == self._key(system):
            return self._accel[1]
        return None

    def remember_acceleration(self, system, a: wp.array) -> None:
        self._accel = (self._key(system), a)

    def advance(self, system, dt):
        y, pred, a = self.buffers(system, 3)
        t = system.time
        system.get_state(y)
        cached = self.cached_acceleration(system)
        a_vec = system.views(a)[1]
        if cached is None:
            system.deriv_eval(y, t, out=a)
        elif cached is not a_vec:  # the fast path's
            wp.copy(a_vec, cached)
        x, v = _halves(y)
        _, a_v = _halves(a)
        _kick(v, a_v, 0.5 * dt)                  # v_half
        _drift(x, v, dt)                          # x1
        wp.copy(pred, y)
        _kick(_halves(pred)[1], a_v, 0.5 * dt)    # predicted v1 for velocity-dependent forces
        system.deriv_eval(pred, t + dt, out=a)
        _kick(v, a_v, 0.5 * dt)                   # v1
        system.set_state(y)
        self._accel = ((system.uid, system.state_version, t + dt, system.step_count + 1), a_vec)

    def fused_step(self, stepper):
        return _FusedVerlet(stepper)


class _FusedSymplecticEuler(FusedStep):
    """The fast path of :class:`SymplecticEuler`: one launch per step (kernels/solvers/symplectic.py)."""

    def __init__(self, stepper):
        super().__init__(stepper)
        self.kernel = cached_kernel(kernels.make_symplectic_euler_step, stepper.evaluation)

    def launches(self, src, dst, first: bool) -> list:
        st = self.stepper
        s = st.precision.scalar
        step = st.record(self.kernel, [*st.common(), src.x, src.v, src.clock, st.ext, s(st.dt), wp.float64(st.dt),
                                       st.limit, st.acc, st.flag, dst.x, dst.v, dst.clock])
        return [*st.before_evaluation(src.x, src.v, src.clock, 0.0), step]


class _FusedVerlet(FusedStep):
    """The fast path of :class:`Verlet`: two launches per step (kernels/solvers/symplectic.py).

    Like the reference, the acceleration at the end of a step starts the next one, unless the
    state was set from outside (``first``) or the scene has colliders (whose response changes the
    state after the step): then the step starts with a fresh evaluation.
    """

    def __init__(self, stepper):
        super().__init__(stepper)
        self.begin, self.end = cached_kernel(kernels.make_verlet_steps, stepper.evaluation)
        p, dev, n = stepper.precision, stepper.device, stepper.system.particle_count
        self.x_pred, self.v_pred, self.a_cache = (wp.zeros(n, dtype=p.vec3, device=dev) for _ in range(3))
        self.a0 = wp.zeros(n if stepper.evaluation.has_respond else 1, dtype=p.vec3, device=dev)

    def start(self, fresh: bool) -> bool:
        """Whether the first step of a run evaluates its starting acceleration: not when the solver's
        shared cache (a step's or a run's, at any dt) still starts it."""
        st = self.stepper
        cached = st.solver.cached_acceleration(st.system)
        if cached is None:
            return True
        if cached is not self.a_cache:
            wp.copy(self.a_cache, cached)
        return False

    def evaluations(self, steps: int, first: bool) -> int:
        """Force evaluations of a run, as the reference counts them: one per step, one more at a fresh
        start, and with colliders one more every step (each step starts afresh)."""
        if self.stepper.evaluation.has_respond:
            return 2 * steps
        return steps + int(first)

    def finished(self) -> None:
        st = self.stepper
        if not st.evaluation.has_respond:
            st.solver.remember_acceleration(st.system, self.a_cache)

    def launches(self, src, dst, first: bool) -> list:
        st = self.stepper
        s, h = st.precision.scalar, st.dt
        fresh = first or st.evaluation.has_respond
        begin = st.record(self.begin, [*st.common(), src.x, src.v, src.clock, st.ext, int(fresh), s(h), s(0.5 * h),
                                       st.acc, self.a_cache, self.a0, st.flag, self.x_pred, self.v_pred, dst.v])
        end = st.record(self.end, [*st.common(), src.x, src.v, src.clock, st.ext, self.x_pred, self.v_pred, self.a0,
                                   s(h), s(0.5 * h), wp.float64(h), st.limit, st.acc, self.a_cache, st.flag, dst.x,
                                   dst.v, dst.clock])
        out = st.before_evaluation(src.x, src.v, src.clock, 0.0) if fresh else []
        return [*out, begin, *st.before_evaluation(self.x_pred, self.v_pred, src.clock, h), end]
