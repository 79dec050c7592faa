"""Adaptive Dormand-Prince 5(4) with embedded error control."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..errors import InstabilityError, SceneError
from ..kernels.solvers import rk45 as kernels
from .base import Solver

__all__ = ["RK45"]

# Dormand & Prince (1980) tableau: A[s] are the coefficients of stage s + 2's argument (stage 7's
# argument is the 5th-order solution, B5); E = B5 - B4 on the stages k1, k3, k4, k5, k6, k7.
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


class RK45(Solver):
    """Dormand-Prince 5(4): adaptive explicit Runge-Kutta with an embedded error estimate.

    ``step(system, dt)`` advances exactly ``dt``, taking as many internal steps as the tolerance
    needs; the last internal step size is remembered between calls (and the last stage is the
    first of the next step, FSAL: 6 deriv_eval calls per internal step). The error of a step is
    the RMS over the free particles' state components of err_i / (atol + rtol max(|y0_i|, |y1_i|));
    a step is accepted when it is <= 1, and the next step is h * clip(0.9 err^(-1/5), 0.2, 5)
    (no growth right after a rejection). Colliders respond once per outer step.

    The outer ``dt`` is not limited by stability (``stability_limit`` is inf): on a stiff system
    the internal steps shrink to about omega_max h ~ 3, which is where an implicit solver pays.

    Args:
        rtol: Relative tolerance per component.
        atol: Absolute tolerance per component [m or m/s].
        max_steps: Most internal steps (accepted and rejected) per outer step; more raises
            InstabilityError.

    Attributes:
        accepted_steps, rejected_steps: Internal step counts so far.
        step_size: The internal step size [s] the next step starts from (None before the first).
    """

    name = "rk45"
    order = 5
    evals_per_step = 6
    stability_limit = math.inf
    safety = 0.9
    min_factor = 0.2
    max_factor = 5.0

    def __init__(self, *, rtol: float = 1e-6, atol: float = 1e-9, max_steps: int = 100_000):
        super().__init__()
        rtol, atol = float(rtol), float(atol)
        if not (math.isfinite(rtol) and math.isfinite(atol) and rtol >= 0.0 and atol >= 0.0 and rtol + atol > 0.0):
            raise SceneError(f"rk45: rtol and atol must be finite, >= 0 and not both 0, got rtol={rtol!r}, atol={atol!r}")
        if int(max_steps) < 1:
            raise SceneError(f"rk45: max_steps must be >= 1, got {max_steps!r}")
        self.rtol, self.atol, self.max_steps = rtol, atol, int(max_steps)
        self.accepted_steps = 0
        self.rejected_steps = 0
        self.step_size = None
        self._cache = None   # (system id, state_version, time) for which k[0] holds f(y)
        self._coeffs = None  # (device, precision) -> stage and error coefficient arrays

    def __repr__(self) -> str:
        return f"RK45(rtol={self.rtol:g}, atol={self.atol:g})"

    def _coefficients(self, system):
        key = (system.device, system.precision.name)
        if self._coeffs is None or self._coeffs[0] != key:
            def arr(c):
                return wp.array(list(c) + [0.0] * (6 - len(c)), dtype=system.precision.scalar, device=system.device)
            self._coeffs = (key, [arr(a) for a in _A], arr(_E))
        return self._coeffs[1], self._coeffs[2]

    def advance(self, system, dt):
        bufs = self.buffers(system, 10)
        y, y1, w, k = bufs[0], bufs[1], bufs[2], bufs[3:]
        stages, e = self._coefficients(system)
        t0 = system.time
        system.get_state(y)
        if self._cache != (id(system), system.state_version, t0):
            system.deriv_eval(y, t0, out=k[0])
        free_components = 6 * int(np.count_nonzero(~system.nailed))
        if free_components == 0:
            return
        dev, sc = system.device, system.scalar
        h = dt if self.step_size is None else self.step_size  # clipped to what is left below
        elapsed, attempts, rejected_last = 0.0, 0, False
        while elapsed < dt:
            final = elapsed + h * (1.0 + 1e-8) >= dt  # no sliver of a step left over
            hs = dt - elapsed if final else h
            t = t0 + elapsed
            for s in range(6):  # stages 2..7; stage 7's argument y1 is the 5th-order solution
                ks = list(k[: s + 1]) + [k[0]] * (5 - s)
                target = y1 if s == 5 else w
                wp.launch(kernels.rk_stage, dim=y.size, inputs=[y, *ks, stages[s], sc(hs)], outputs=[target],
                          device=dev)
                system.deriv_eval(target, t + _C[s + 1] * hs, out=k[s + 1])
            wp.launch(kernels.rk_error, dim=y.size,
                      inputs=[y, y1, k[0], k[2], k[3], k[4], k[5], k[6], e, sc(hs), sc(self.atol), sc(self.rtol)],
                      outputs=[w], device=dev)
            err = math.sqrt(system.sum(w) / free_components)
            attempts += 1
            if err <= 1.0:
                factor = self.max_factor if err == 0.0 else self.safety * err ** -0.2
                factor = min(factor, 1.0 if rejected_last else self.max_factor)
                h_next = hs * max(self.min_factor, factor)
                wp.copy(y, y1)
                wp.copy(k[0], k[6])  # FSAL: the last stage is f at the new state
                self.accepted_steps += 1
                elapsed = dt if final else elapsed + hs
                h = max(h_next, h) if final else h_next  # a step cut short at dt keeps its own size
                rejected_last = False
            else:
                factor = self.safety * err ** -0.2 if math.isfinite(err) else self.min_factor
                h = hs * max(self.min_factor, min(1.0, factor))
                self.rejected_steps += 1
                rejected_last = True
            if elapsed < dt and (attempts >= self.max_steps or h <= 4.0 * np.finfo(np.float64).eps * max(abs(t), dt)):
                self._fail(system, w, attempts, h, t)
        self.step_size = h
        system.set_state(y)
        self._cache = (id(system), system.state_version, t0 + dt)

    def _fail(self, system, w, attempts, h, t) -> None:
        comp = int(np.argmax(np.nan_to_num(w.numpy(), nan=np.inf)))
        particle = (comp % (3 * system.particle_count)) // 3
        raise InstabilityError(
            f"rk45: could not meet rtol={self.rtol:g}, atol={self.atol:g} at step {system.step_count} "
            f"(t = {t:.6g} s): {attempts} internal steps, step size down to {h:.3g} s; largest error at particle "
            f"{particle}; loosen the tolerances or use implicit-euler for stiff systems",
            step=system.step_count, time=t, particle=particle)
