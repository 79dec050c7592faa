"""Adaptive Dormand-Prince 5(4) with embedded error control."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..kernels.solvers import embedded as kernels
from ..kernels.modules import typed_launch
from .embedded import DEFAULT_TOLERANCES, AdaptiveRungeKutta, FusedSteps, _Internal, stability_polynomial
from .stability import rk_max_stable_dt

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


def _dense() -> np.ndarray:
    """The tableau's rows A [6, 6] (row m: stage m + 1's argument; row 5 B5), zero-padded: the fused
    stages' dense layout (kernels/solvers/embedded.py ``Method(6)``)."""
    return np.array([list(r) + [0.0] * (6 - len(r)) for r in _A])


def error_sums_array(device, precision, count: int) -> wp.array:
    """Where the sums of RK45's error terms go, shape [count]: float64 on the CPU (NumPy's pairwise
    sum in float64, ~10x faster than a launch), the precision's scalar elsewhere (Warp's array_sum)."""
    cpu = wp.get_device(device).is_cpu
    return wp.zeros(count, dtype=wp.float64 if cpu else precision.scalar, device=device)


def error_sums(system, w: wp.array, out: wp.array) -> None:
    """The sum of the error terms ``w`` (flat) into ``out[0]`` (:func:`error_sums_array`): the
    system's own sum (system.sum: NumPy's pairwise sum in float64 on the CPU, array_sum elsewhere),
    left on the device."""
    if system.device.is_cpu:
        out.numpy()[0] = np.sum(w.numpy(), dtype=np.float64)
    else:
        wp.utils.array_sum(w, out=out)


class RK45(AdaptiveRungeKutta):
    """Dormand-Prince 5(4): adaptive explicit Runge-Kutta with an embedded error estimate.

    ``step(system, dt)`` advances exactly ``dt``, taking as many internal steps as the tolerance
    needs; the last internal step size is remembered between calls (and the last stage is the
    first of the next step, FSAL: 6 deriv_eval calls per internal step). The error of a step is
    the RMS over the free particles' state components of err_i / (atol + rtol max(|y0_i|, |y1_i|));
    a step is accepted when it is < 1, and the next step is h * clip(0.9 err^(-1/5), 0.2, 5)
    (no growth right after a rejection). Colliders respond once per outer step.

    The outer ``dt`` is not limited by stability (``stability_limit`` is inf): on a stiff system
    the internal steps shrink to about omega_max h ~ 3, which is where an implicit solver pays.

    Args:
        rtol: Relative tolerance per component; None: the precision's default (1e-6 in float64,
            1e-4 in float32; see :data:`DEFAULT_TOLERANCES`), resolved when the solver first
            meets a system. Tolerances the precision cannot resolve are refused (SceneError).
        atol: Absolute tolerance per component [m or m/s]; None: the precision's default (1e-9
            in float64, 1e-6 in float32).
        max_steps: Most internal steps (accepted and rejected) per outer step; more raises
            InstabilityError.
        adaptive: False takes exactly one internal step of ``dt`` per ``step`` with no error
            control (the fixed-step 5th-order method, for convergence studies); it is then
            stable for omega dt < 0.997 (imaginary axis) and c dt < 3.31 (real axis).

    The counts and tolerances in use are :class:`AdaptiveRungeKutta`'s attributes.
    """

    name = "rk45"
    order = 5
    evals_per_step = 6
    last = 6
    _w = None  # (system id, dim, precision) -> the reference path's error terms
    _sum = None  # (system id, device, precision) -> the error terms' sum on the device
    control_kernel = kernels.rk45_control
    max_factor = 5.0
    error_order = 4
    fixed_limits = (0.997, 3.306)
    #: (rtol, atol) per precision when not given.
    default_tolerances = DEFAULT_TOLERANCES

    def max_stable_dt(self, system) -> float:
        """inf when adaptive (the internal steps adapt); with ``adaptive=False`` the largest dt at
        which the 5th-order method's stability polynomial holds every mode of the scene."""
        if self.adaptive:
            return math.inf
        a = np.zeros((6, 6))
        for s, row in enumerate(_A[:5]):
            a[s + 1, : len(row)] = row
        return rk_max_stable_dt(stability_polynomial(a, _A[5]), system.omega_max(), system.damping_floor(),
                                system.damping_rate_max())

    def _coefficients(self, system):
        """The tableau on the device: A [7, 6] (row s: stage s's argument; row 6 B5, the solution's) and E [6]."""
        key = (system.device, system.precision.name)
        if self._coeffs is None or self._coeffs[0] != key:
            p, dev = system.precision, system.device
            self._coeffs = (key, wp.array(np.vstack([np.zeros(6), _dense()]), dtype=p.scalar, device=dev),
                            wp.array(np.array(_E), dtype=p.scalar, device=dev))
        return self._coeffs[1], self._coeffs[2]

    def _make_fused(self, system, rtol, atol) -> FusedSteps:
        p, dev = system.precision, system.device
        return FusedSteps(system, kernels.Method(self.last), wp.array(_dense().astype(p.np_dtype), dtype=p.scalar,
                                                                      device=dev),
                          wp.array(np.array(_E, dtype=p.np_dtype), dtype=p.scalar, device=dev),
                          _C, wp.empty(system.dim, dtype=p.scalar, device=dev), None, (rtol, atol))

    def _internal(self, system, fast, rtol, atol) -> _Internal:
        sums = self._sums(system)

        def norm_sums(w):  # the sum of the scaled squared error terms, into sums on the device
            error_sums(system, w, sums)
            return sums

        if fast is not None:
            def attempt(t, hs, free_count):
                fast.step(t, hs)
                return norm_sums(fast.w) if self.adaptive else None

            return _Internal(lambda: fast.y, fast.f0, fast.w, attempt, fast.accept, lambda t0, interval: interval)
        work = self.workspace(system, vectors=False)
        y, y1, _, k, rows, _ = work
        w = self._error_terms(system)
        a, e = self._coefficients(system)
        dev, sc = system.device, system.scalar

        def attempt(t, hs, free_count):  # stages 1..6; stage 6's argument y1 is the 5th-order solution
            self.reference_stages(system, a, _C, work, t, hs)
            if not self.adaptive:
                return None
            typed_launch(kernels.rk45_error, dim=y.size, inputs=[e, y, y1, k, sc(hs), sc(atol), sc(rtol)], outputs=[w],
                      device=dev)
            return norm_sums(w)

        def accept():
            wp.copy(y, y1)
            wp.copy(rows[0], rows[6])  # FSAL: the last stage is f at the new state

        return _Internal(lambda: y, rows[0], w, attempt, accept, lambda t0, interval: interval)

    def _sums(self, system) -> wp.array:
        """The sum of the error terms, [1] on the device (:func:`error_sums_array`), one per system."""
        key = (id(system), system.device, system.precision.name)
        if self._sum is None or self._sum[0] != key:
            self._sum = (key, error_sums_array(system.device, system.precision, 1))
        return self._sum[1]

    def _error_terms(self, system) -> wp.array:
        """The reference path's scaled squared error terms, flat [dim] (one array per system)."""
        key = (id(system), system.dim, system.precision.name)
        if self._w is None or self._w[0] != key:
            self._w = (key, wp.empty(system.dim, dtype=system.precision.scalar, device=system.device))
        return self._w[1]

    def _worst_particle(self, system, w) -> int:
        comp = int(np.argmax(np.nan_to_num(w.numpy(), nan=np.inf)))  # w: one term per state component
        return (comp % (3 * system.particle_count)) // 3
