"""Explicit Runge-Kutta solvers on the whole phase-space vector: Euler, Midpoint, RK4."""

from __future__ import annotations

import math

import warp as wp

from ..kernels.solvers import explicit as kernels
from ..kernels.fused import cached_kernel
from ..kernels.modules import typed_launch
from .base import FusedStep, Solver
from .stability import rk_max_stable_dt

__all__ = ["Euler", "Midpoint", "RK4"]


def axpy(a: wp.array, b: wp.array, h: float, out: wp.array) -> wp.array:
    """out = a + h b over flat state arrays."""
    typed_launch(kernels.axpy, dim=out.size, inputs=[a, b, out.dtype(h)], outputs=[out], device=out.device)
    return out


class _FusedRungeKutta(FusedStep):
    """The fast path of an explicit Runge-Kutta solver whose stage j + 1 uses only stage j (Euler,
    midpoint, RK4): one launch per stage (kernels/solvers/explicit.py), the same arithmetic as the
    solver's ``advance``.

    Args:
        stepper: The stepper.
        time_offsets: c_j h for each stage, as fractions c_j of h.
        next_coefficients: a_{j+1,j} (fractions of h) for each stage but the last.
        weights: w_j of the final combination y1 = y + hb sum_j w_j k_j.
        final_divisor: hb = h / final_divisor, computed in the system's precision (RK4: 6).
    """

    def __init__(self, stepper, time_offsets, next_coefficients, weights, final_divisor=1.0):
        super().__init__(stepper)
        stages = len(weights)
        # One kernel per kind of stage (first, middle, last), its branches fixed when it is compiled.
        # Four stages (RK4): the last adds up the position part from the stage arguments, kept in
        # three buffers (not carried in memory by every stage: 24 B a particle less per step).
        self.four = four = stages == 4
        self.kernels = [cached_kernel(kernels.make_rk_stage, stepper.evaluation, kind)
                        for kind in self.stage_kinds(stages)]
        self.time_offsets, self.next_coefficients, self.weights = time_offsets, next_coefficients, weights
        self.final_divisor = final_divisor
        p, dev, n = stepper.precision, stepper.device, stepper.system.particle_count
        self.args = [wp.empty(2 * n, dtype=p.vec3, device=dev) for _ in range(3 if four else 2)]
        self.sums = wp.zeros(2 * n, dtype=p.vec3, device=dev)
        self.a0 = wp.zeros(n if stepper.evaluation.has_respond else 1, dtype=p.vec3, device=dev)

    @classmethod
    def stage_kinds(cls, stages: int) -> list:
        """The kinds (first, last, second, four) of a method's stage kernels (make_rk_stage)."""
        four = stages == 4
        return [(j == 0, j == stages - 1, j == 1, four) for j in range(stages)]

    def launches(self, src, dst, first: bool) -> list:
        st, n = self.stepper, self.stepper.system.particle_count
        p, h = st.precision, st.dt
        s = p.scalar
        hb = s(p.np_dtype(h) / p.np_dtype(self.final_divisor))
        stages = len(self.weights)
        out = []
        arg_x, arg_v = src.x, src.v
        w = self.weights
        v_2, v_3 = (self.args[0][n:], self.args[1][n:]) if self.four else (src.v, src.v)  # (Y_2's, Y_3's velocities)
        w_123 = [s(w[k]) for k in range(3)] if self.four else [s(0.0)] * 3
        for j in range(stages):
            last = j == stages - 1
            if last:
                out_x, out_v = dst.x, dst.v
            else:
                buf = self.args[j % len(self.args)]
                out_x, out_v = buf[:n], buf[n:]
            coef = 0.0 if last else self.next_coefficients[j] * h
            out += st.before_evaluation(arg_x, arg_v, src.clock, self.time_offsets[j] * h)
            out.append(st.record(self.kernels[j], [
                *st.common(), src.x, src.v, arg_x, arg_v, src.clock, st.ext, v_2, v_3,
                wp.float64(self.time_offsets[j] * h), s(w[j]), s(w[j - 1] if j else 0.0), *w_123, s(coef),
                int(j == 0), int(last), hb, s(h),
                wp.float64(h), st.limit, st.acc, self.sums[:n], self.sums[n:], self.a0, st.flag, out_x, out_v,
                dst.clock]))
            arg_x, arg_v = out_x, out_v
        return out


class _ExplicitRungeKutta(Solver):
    """Explicit Runge-Kutta solvers: their limits come from their stability polynomial."""

    #: R(z) = sum_k stability_polynomial[k] z^k.
    stability_polynomial = (1.0, 1.0)

    def max_stable_dt(self, system) -> float:
        return rk_max_stable_dt(self.stability_polynomial, system.omega_max(), system.damping_floor(),
                                system.damping_rate_max())


class Euler(_ExplicitRungeKutta):
    """Explicit Euler: y1 = y0 + h f(y0, t). Order 1; unstable on undamped springs."""

    name = "euler"
    order = 1
    evals_per_step = 1
    stability_limit = 0.0
    stability_polynomial = (1.0, 1.0)

    def advance(self, system, dt):
        y, y1 = self.buffers(system, 2)
        system.get_state(y)
        k1 = system.deriv_eval(y, system.time)
        system.set_state(axpy(y, k1, dt, y1))

    def fused_step(self, stepper):
        return _FusedRungeKutta(stepper, (0.0,), (), (1.0,))


class Midpoint(_ExplicitRungeKutta):
    """Explicit midpoint (RK2): y1 = y0 + h f(y0 + h/2 f(y0, t), t + h/2). Order 2."""

    name = "midpoint"
    order = 2
    evals_per_step = 2
    stability_limit = 0.0
    stability_polynomial = (1.0, 1.0, 0.5)

    def advance(self, system, dt):
        y, tmp, k = self.buffers(system, 3)
        t = system.time
        system.get_state(y)
        system.deriv_eval(y, t, out=k)
        axpy(y, k, 0.5 * dt, tmp)
        system.deriv_eval(tmp, t + 0.5 * dt, out=k)
        system.set_state(axpy(y, k, dt, tmp))

    def fused_step(self, stepper):
        return _FusedRungeKutta(stepper, (0.0, 0.5), (0.5,), (0.0, 1.0))


class RK4(_ExplicitRungeKutta):
    """Classical fourth-order Runge-Kutta. Order 4; stable for omega dt < 2 sqrt(2)."""

    name = "rk4"
    order = 4
    evals_per_step = 4
    stability_limit = 2.0 * math.sqrt(2.0)
    damping_limit = 2.785  # RK4's stability region on the negative real axis
    stability_polynomial = (1.0, 1.0, 1.0 / 2.0, 1.0 / 6.0, 1.0 / 24.0)

    def advance(self, system, dt):
        y, tmp, k1, k2, k3, k4 = self.buffers(system, 6)
        t, h = system.time, dt
        system.get_state(y)
        system.deriv_eval(y, t, out=k1)
        system.deriv_eval(axpy(y, k1, 0.5 * h, tmp), t + 0.5 * h, out=k2)
        system.deriv_eval(axpy(y, k2, 0.5 * h, tmp), t + 0.5 * h, out=k3)
        system.deriv_eval(axpy(y, k3, h, tmp), t + h, out=k4)
        typed_launch(kernels.rk4_combine, dim=y.size, inputs=[y, k1, k2, k3, k4, y.dtype(h)], outputs=[tmp],
                  device=y.device)
        system.set_state(tmp)

    def fused_step(self, stepper):
        return _FusedRungeKutta(stepper, (0.0, 0.5, 0.5, 1.0), (0.5, 0.5, 1.0), (1.0, 2.0, 2.0, 1.0), 6.0)
