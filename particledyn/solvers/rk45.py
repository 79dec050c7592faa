"""Adaptive Dormand-Prince 5(4) with embedded error control."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import warp as wp

from .. import validate
from ..errors import InstabilityError, SceneError
from ..kernels import stepper as fused_kernels
from ..kernels.solvers import rk45 as kernels
from .base import Solver
from .stability import rk_max_stable_dt

__all__ = ["RK45", "AdaptiveRungeKutta", "DEFAULT_TOLERANCES", "RESOLUTION", "check_tolerances", "resolve_tolerances",
           "stability_polynomial", "FusedSteps"]

#: Default (rtol, atol) of the adaptive solvers per precision. float64: rtol 1e-6 (4.5e9 eps),
#: atol 1e-9 [m, m/s]. float32: rtol 1e-4 (840 eps) and atol 1e-6 (8 eps of a 1 m coordinate):
#: the estimate of a step's error carries the rounding of its stage arguments, h * ks/m * eps |x|,
#: and a tolerance near eps makes the controller chase that noise with ever smaller steps
#: (1e-6 took 2.4e-6 s steps on the default hanging cloth).
DEFAULT_TOLERANCES = {"float32": (1e-4, 1e-6), "float64": (1e-6, 1e-9)}
#: The tightest tolerance band a precision resolves, in machine epsilons of a component's value
#: (SciPy raises rtol to this floor, 100 eps, with a warning; particledyn refuses).
RESOLUTION = 100.0


def check_tolerances(name: str, rtol, atol) -> tuple[float | None, float | None]:
    """Validates tolerances given to a solver's constructor (None: the precision's default).

    Raises:
        SceneError: a tolerance that is negative or not finite, or both 0.
    """
    values = []
    for what, value in (("rtol", rtol), ("atol", atol)):
        if value is None:
            values.append(None)
            continue
        value = validate.number(value, f"{name}: {what}")  # no strings, bytes or bools
        if not math.isfinite(value) or value < 0.0:
            raise SceneError(f"{name}: {what} must be finite and >= 0, got {what}={value!r}")
        values.append(value)
    if values[0] == 0.0 and values[1] == 0.0:
        raise SceneError(f"{name}: rtol and atol must not both be 0")
    return values[0], values[1]


def resolve_tolerances(name: str, rtol, atol, precision, y_max: float,
                       defaults: dict | None = None) -> tuple[float, float]:
    """The (rtol, atol) a solver uses on a system of ``precision``: the given ones, or the
    precision's ``defaults`` (:data:`DEFAULT_TOLERANCES` if None) for those not given.

    A tolerance band atol + rtol |y_i| narrower than RESOLUTION eps |y_i| is below what the
    precision resolves: it holds when rtol >= RESOLUTION eps, or when atol >= RESOLUTION eps
    y_max for the largest state component ``y_max`` of the free particles.

    Raises:
        SceneError: tolerances that the precision cannot resolve, with the smallest that it can.
    """
    d_rtol, d_atol = (defaults or DEFAULT_TOLERANCES)[precision.name]
    rtol = d_rtol if rtol is None else rtol
    atol = d_atol if atol is None else atol
    if rtol + atol <= 0.0:
        raise SceneError(f"{name}: rtol and atol must not both be 0")
    floor = RESOLUTION * precision.eps
    scale = max(float(y_max), 1e-300)
    if rtol < floor and atol < floor * scale:
        raise SceneError(
            f"{name}: rtol={rtol:g}, atol={atol:g} are below what {precision.name} resolves: {RESOLUTION:g} eps is "
            f"rtol {floor:.2g} (or atol {floor * scale:.2g} for this state, |y| up to {scale:.3g}); use rtol >= "
            f"{floor:.2g} (the {precision.name} default is rtol={d_rtol:g}, atol={d_atol:g})"
            + (" or precision float64" if precision.name == "float32" else ""))
    return rtol, atol


def stability_polynomial(a: np.ndarray, b: np.ndarray) -> tuple[float, ...]:
    """Coefficients of R(z) = 1 + z b^T (I - z A)^-1 1 = sum_k r_k z^k of an explicit Runge-Kutta
    method with stage matrix ``a`` [s, s] and weights ``b`` [s]: r_0 = 1, r_k = b^T A^(k-1) 1."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    coeffs, v = [1.0], np.ones(len(b))
    for _ in range(len(b)):
        coeffs.append(float(b @ v))
        v = a @ v
    return tuple(coeffs)


def free_components(system) -> np.ndarray:
    """Boolean mask of the state components [dim] that belong to free particles."""
    free = np.repeat(~system.nailed, 3)
    return np.concatenate([free, free])


class FusedSteps:
    """The fast path of an embedded Runge-Kutta pair (RK45, DOP853): one internal step as one native
    call, the same arithmetic as the solver's reference step on the fused derivative.

    Each stage is one launch of a kernel generated for the scene (``kernels/solvers/<solver>.py``
    ``make_fused_stage``: the fused derivative's code at the stage's argument, then per particle the
    combination forming the next stage's argument, or the solution and its error terms), on the CPU
    after the springs' scatter pass (as ``system.derivative``); the stage times and the step size
    are read from small device arrays that the host writes before each step, so the step's launches
    (and DOP853's error sum) are recorded once per FSAL parity and replayed: on the CPU from a
    Warp CPU graph (one native call), elsewhere as recorded launches. The first and the last
    (FSAL) stage swap rows of the stage array on each accepted step (:attr:`parity`), and the
    solution goes to the other of two state buffers: an accepted step copies nothing.

    Args:
        system: The particle system (its composition must have no forces without fused terms).
        make_stage: The stage kernel factory (over a ``kernels.stepper.Evaluation``).
        first: The kernel of stage 1's argument (``first_argument``).
        a, e: The tableau's device arrays (the stage kernels' layout). c: The stage times as
            fractions of h [stages + 1] (float64; c[stages] = 1: the FSAL stage at t + h).
        w: The error terms' array that the last stages write (RK45: flat [dim], written through its
            3-vector view; DOP853: [2n] of vec2). sums: A device array that the error terms are summed
            into inside the step (None: the caller sums ``w``).
        tolerances: (rtol, atol), baked into the recorded launches.
        extra: More arguments of ``make_stage`` (hashable: kernels are cached by them).

    Raises:
        NotFusable: a scene that the fast path cannot compose, or with forces without fused terms
            (their ``apply`` runs on the host between launches).
    """

    #: 3-vectors of padding after each row of the state and stage arrays.
    PAD = 16

    def __init__(self, system, make_stage, first, a, e, c, w, sums, tolerances, extra: tuple = ()):
        from ..fused import NotFusable

        comp = system.composition()
        if comp.external:
            raise NotFusable("forces without fused terms")
        p, dev, n = system.precision, system.device, system.particle_count
        self.system, self.comp, self.tolerances = system, comp, tuple(tolerances)
        self.cpu = dev.is_cpu
        ev = fused_kernels.evaluation(comp, p, self.cpu)
        self.kernel = fused_kernels.cached_kernel(make_stage, ev, *extra)
        self.first = first
        self.scatter = (fused_kernels.cached_kernel(fused_kernels.make_scatter_at_kernel, ev)
                        if self.cpu and comp.has_scatter else None)
        self.acc = wp.zeros(n if self.scatter is not None else 1, dtype=p.vec3, device=dev)
        self.ext = wp.zeros(1, dtype=p.vec3, device=dev)
        self.a, self.e, self.c = a, e, np.asarray(c, dtype=np.float64)
        self.stages = len(self.c) - 1
        self.w, self.sums = w, sums
        self.w_view = self.vectors(w) if w.dtype is p.scalar else w
        self.times = wp.zeros(self.stages + 1, dtype=wp.float64, device=dev)
        self.h = wp.zeros(1, dtype=p.scalar, device=dev)
        # The host writes them through NumPy views: of the arrays themselves on the CPU, else of host
        # arrays copied over before each step (pageable memory: reusable as soon as the copy returns).
        self._host = None if self.cpu else (wp.zeros_like(self.times, device="cpu"), wp.zeros_like(self.h, device="cpu"))
        self.host_times, self.host_h = (a.numpy() for a in (self._host or (self.times, self.h)))
        # The stages: rows of one array, each padded by PAD 3-vectors (a kernel thread reads particle i
        # of every row, and rows a multiple of 4 KiB apart, 2n 3-vectors of 24 B at n = 1024, fall
        # into the same sets of the L1 cache; measured: no faster at 32 x 32, within the noise). One
        # allocation per array: a CPU graph resolves each pointer it records within the allocation it
        # first saw at that address.
        self.ys = [wp.empty(system.dim, dtype=p.scalar, device=dev) for _ in range(2)]
        self.args = [wp.empty(system.dim, dtype=p.scalar, device=dev) for _ in range(2)]
        flat = wp.empty((self.stages + 1, system.dim + 3 * self.PAD), dtype=p.scalar, device=dev)
        self.k = wp.array(ptr=flat.ptr, dtype=p.vec3, shape=(self.stages + 1, 2 * n + self.PAD), device=dev,
                          copy=False)
        self._flat = flat  # (the owner of the stages' memory)
        self.rows = [flat[j][: system.dim] for j in range(self.stages + 1)]
        self.vk = self.k[:, : 2 * n]
        #: 0 or 1: the state is ys[parity], stage 0 (f of it) is the stage array's row 0 or the last one.
        self.parity = 0
        self._recorded = {}

    def vectors(self, flat):
        return wp.array(ptr=flat.ptr, dtype=self.system.precision.vec3, shape=(2 * self.system.particle_count,),
                        device=self.system.device, copy=False)

    @property
    def y(self):
        """The state (flat [dim]) the next step starts from."""
        return self.ys[self.parity]

    @property
    def f0(self):
        """Stage 0 (f of the state), flat [dim]."""
        return self.rows[0 if self.parity == 0 else self.stages]

    def _launches(self, parity: int):
        system, dev, n = self.system, self.system.device, self.system.particle_count
        p = system.precision
        r0 = 0 if parity == 0 else self.stages
        y, y1 = self.vectors(self.ys[parity]), self.vectors(self.ys[1 - parity])
        args = [self.vectors(a) for a in self.args]
        rtol, atol = (p.scalar(v) for v in self.tolerances)
        common = [self.comp.value, system.mass, system.inv_mass, system.free, self.a, self.e]
        out = [wp.launch(self.first, dim=2 * n, inputs=[self.a, r0, y, self.vk, self.h], outputs=[args[0]],
                         device=dev, record_cmd=True).launch]
        for s in range(1, self.stages + 1):
            arg = y1 if s == self.stages else args[(s - 1) % 2]
            target = y1 if s == self.stages - 1 else args[s % 2]
            ax, av = arg[:n], arg[n:]
            clock = self.times[s : s + 1]
            if self.scatter is not None:
                for j, count in enumerate(self.comp.scatter_counts):
                    out.append(wp.launch(self.scatter, dim=count, inputs=[self.comp.value, j, ax, av, clock, self.acc],
                                         device=dev, record_cmd=True).launch)
            out.append(wp.launch(self.kernel, dim=n, inputs=[*common, s, r0, y, ax, av, clock, self.h, self.ext, atol,
                                                            rtol, self.acc, self.vk, target, self.w_view],
                                 device=dev, record_cmd=True).launch)
        if self.sums is not None:
            w, sums = self.w, self.sums
            out.append(lambda: wp.utils.array_sum(w, out=sums))
        if not self.cpu:
            return out
        with wp.ScopedCapture(device=dev, force_module_load=False) as capture:
            for launch in out:
                launch()
        graph = capture.graph
        return [lambda: wp.capture_launch(graph)]

    def step(self, t: float, h: float) -> None:
        """The stages of one internal step of size h [s] from (ys[parity], t): the solution into
        ys[1 - parity], the last stage into the other FSAL row, the error terms into ``w`` (and
        ``sums``). :meth:`accept` makes it the state."""
        self.host_times[:] = t + self.c * h  # t + c_s h, as the reference's Python floats
        self.host_h[0] = h
        if self._host is not None:
            wp.copy(self.times, self._host[0])
            wp.copy(self.h, self._host[1])
        launches = self._recorded.get(self.parity)
        if launches is None:
            launches = self._recorded[self.parity] = self._launches(self.parity)
        for launch in launches:
            launch()
        self.system.eval_count += self.stages

    def accept(self) -> None:
        self.parity = 1 - self.parity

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


class _Internal(NamedTuple):
    """One embedded method's internal steps on one system, for the shared controller."""
    y: object  # a callable: the current state buffer
    f0: object  # the buffer holding f(y) (the first stage)
    w: object  # the error terms of the last attempt (for the failure message)
    attempt: object  # attempt(t, h, free_count) -> the error norm (None when not adaptive)
    accept: object  # accept(): y <- the attempt's solution, f0 <- its last stage (FSAL)
    first: object  # first(t0, interval) -> the first internal step [s]


class AdaptiveRungeKutta(Solver):
    """What the embedded Dormand-Prince solvers share: tolerances per precision, the fast path's
    internal steps (:class:`FusedSteps`) and SciPy's step-size controller (``RungeKutta._step_impl``).

    A step of error norm err < 1 is accepted and the next is h * min(max_factor, safety err^(-1 /
    (error_order + 1))), not growing right after a rejection; a rejected step retries at h *
    max(min_factor, safety err^(...)). ``step(system, dt)`` lands exactly on dt (a step cut short
    to do so keeps the step size it had). Subclasses give the method: ``_internal`` (its stages and
    error norm on a system), ``_make_fused`` (its fused stages) and ``_worst_particle``.
    """

    stability_limit = math.inf
    safety = 0.9
    min_factor = 0.2
    #: The largest growth of the step after an accepted step.
    max_factor = 5.0
    #: err ~ h^(error_order + 1): the controller's exponent is -1 / (error_order + 1).
    error_order = 4
    #: (stability_limit, damping_limit) of the fixed-step method (``adaptive=False``).
    fixed_limits = (0.0, 0.0)
    #: (rtol, atol) per precision when not given.
    default_tolerances = DEFAULT_TOLERANCES

    def __init__(self, *, rtol: float | None = None, atol: float | None = None, max_steps: int = 100_000,
                 adaptive: bool = True):
        super().__init__()
        self._given = check_tolerances(self.name, rtol, atol)
        if int(max_steps) < 1:
            raise SceneError(f"{self.name}: max_steps must be >= 1, got {max_steps!r}")
        self.max_steps = int(max_steps)
        self.adaptive = bool(adaptive)
        if not self.adaptive:  # the method's own stability region (|R(z)| <= 1 on the axes)
            self.stability_limit, self.damping_limit = self.fixed_limits
        self.rtol, self.atol = self._given
        self._resolved_for = None
        self.accepted_steps = 0
        self.rejected_steps = 0
        self.step_size = None
        self._cache = None   # (system id, state_version, time, fused steps) for which f0 holds f(y)
        self._coeffs = None  # (device, precision) -> the tableau's device arrays
        self._fast = None    # (system and tolerances, FusedSteps or None): the fast path's internal steps

    def __repr__(self) -> str:
        tol = ", ".join(f"{k}={v:g}" if v is not None else f"{k}=default" for k, v in (("rtol", self.rtol),
                                                                                        ("atol", self.atol)))
        return f"{type(self).__name__}({tol}{'' if self.adaptive else ', adaptive=False'})"

    def tolerances(self, system) -> tuple[float, float]:
        """The (rtol, atol) used on ``system``: resolved for its precision on first meeting it."""
        key = (id(system), system.precision.name)
        if self._resolved_for != key:
            y = np.abs(system.get_state().numpy())[free_components(system)]
            self.rtol, self.atol = resolve_tolerances(self.name, *self._given, system.precision,
                                                      float(y.max()) if y.size else 1.0, self.default_tolerances)
            self._resolved_for = key
        return self.rtol, self.atol

    def fused(self, system):
        """The fast path's internal steps (:class:`FusedSteps`) on ``system``, or None where it does
        not apply: a reference step (``step`` without ``fast``), or a scene the fast path cannot
        compose or with forces without fused terms (then the stages go through ``system.derivative``
        one call each)."""
        if self._evaluate is None or self._evaluate != system.derivative:
            return None
        from ..fused import NotFusable

        rtol, atol = self.tolerances(system)
        key = (system.uid, system.model_version, system.dim, system.precision.name, system.device, rtol, atol)
        if self._fast is None or self._fast[0] != key:
            try:
                fast = self._make_fused(system, rtol, atol)
            except NotFusable:
                fast = None
            self._fast = (key, fast)
        return self._fast[1]

    def _make_fused(self, system, rtol, atol) -> FusedSteps:
        raise NotImplementedError

    def _internal(self, system, fast, rtol, atol) -> _Internal:
        raise NotImplementedError

    def _worst_particle(self, system, w) -> int:
        raise NotImplementedError

    def advance(self, system, dt):
        rtol, atol = self.tolerances(system)
        fast = self.fused(system)
        run = self._internal(system, fast, rtol, atol)
        t0 = system.time
        system.get_state(run.y())
        if self._cache != (id(system), system.state_version, t0, fast):
            self.evaluate(system, run.y(), t0, run.f0)
        free_count = 6 * int(np.count_nonzero(~system.nailed))
        if free_count == 0:
            return
        if not self.adaptive:
            run.attempt(t0, dt, free_count)
            run.accept()
            self.accepted_steps += 1
        else:
            h = self.step_size if self.step_size is not None else run.first(t0, dt)
            exponent = -1.0 / (self.error_order + 1)
            elapsed, attempts, rejected = 0.0, 0, False
            while elapsed < dt:
                final = elapsed + h * (1.0 + 1e-8) >= dt  # no sliver of a step left over
                hs = dt - elapsed if final else h
                t = t0 + elapsed
                err = run.attempt(t, hs, free_count)
                attempts += 1
                if err < 1.0:
                    factor = self.max_factor if err == 0.0 else min(self.max_factor, self.safety * err**exponent)
                    if rejected:
                        factor = min(1.0, factor)
                    run.accept()
                    self.accepted_steps += 1
                    elapsed = dt if final else elapsed + hs
                    h = max(hs * factor, h) if final else hs * factor  # a step cut short at dt keeps its own size
                    rejected = False
                else:
                    factor = self.safety * err**exponent if math.isfinite(err) else self.min_factor
                    h = hs * max(self.min_factor, factor)
                    self.rejected_steps += 1
                    rejected = True
                if elapsed < dt and (attempts >= self.max_steps
                                     or h <= 4.0 * np.finfo(np.float64).eps * max(abs(t), dt)):
                    self._fail(system, run.w, attempts, h, t)
            self.step_size = h
        system.set_state(run.y())
        self._cache = (id(system), system.state_version, t0 + dt, fast)

    def _fail(self, system, w, attempts, h, t) -> None:
        particle = self._worst_particle(system, w)
        raise InstabilityError(
            f"{self.name}: could not meet rtol={self.rtol:g}, atol={self.atol:g} at step {system.step_count} "
            f"(t = {t:.6g} s): {attempts} internal steps, step size down to {h:.3g} s; largest error at particle "
            f"{particle}; loosen the tolerances or use implicit-euler for stiff systems",
            step=system.step_count, time=t, particle=particle)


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

    Attributes:
        accepted_steps, rejected_steps: Internal step counts so far.
        step_size: The internal step size [s] the next step starts from (None before the first).
        rtol, atol: The tolerances in use (None before the first step when not given).
    """

    name = "rk45"
    order = 5
    evals_per_step = 6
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
        key = (system.device, system.precision.name)
        if self._coeffs is None or self._coeffs[0] != key:
            def arr(c):
                return wp.array(list(c) + [0.0] * (6 - len(c)), dtype=system.precision.scalar, device=system.device)
            self._coeffs = (key, [arr(a) for a in _A], arr(_E))
        return self._coeffs[1], self._coeffs[2]

    def _make_fused(self, system, rtol, atol) -> FusedSteps:
        p, dev = system.precision, system.device
        a = np.array([list(r) + [0.0] * (6 - len(r)) for r in _A], dtype=p.np_dtype)
        return FusedSteps(system, kernels.make_fused_stage, kernels.first_argument,
                          wp.array(a, dtype=p.scalar, device=dev),
                          wp.array(np.array(_E, dtype=p.np_dtype), dtype=p.scalar, device=dev),
                          _C, wp.empty(system.dim, dtype=p.scalar, device=dev), None, (rtol, atol))

    def _internal(self, system, fast, rtol, atol) -> _Internal:
        def norm(w, free_count):  # the RMS of the scaled error terms
            return math.sqrt(system.sum(w) / free_count)

        if fast is not None:
            def attempt(t, hs, free_count):
                fast.step(t, hs)
                return norm(fast.w, free_count) if self.adaptive else None

            return _Internal(lambda: fast.y, fast.f0, fast.w, attempt, fast.accept, lambda t0, interval: interval)
        bufs = self.buffers(system, 10)
        y, y1, w, k = bufs[0], bufs[1], bufs[2], bufs[3:]
        stages, e = self._coefficients(system)
        dev, sc = system.device, system.scalar

        def attempt(t, hs, free_count):  # stages 2..7; stage 7's argument y1 is the 5th-order solution
            for s in range(6):
                ks = list(k[: s + 1]) + [k[0]] * (5 - s)
                target = y1 if s == 5 else w
                wp.launch(kernels.rk_stage, dim=y.size, inputs=[y, *ks, stages[s], sc(hs)], outputs=[target],
                          device=dev)
                self.evaluate(system, target, t + _C[s + 1] * hs, k[s + 1])
            if not self.adaptive:
                return None
            wp.launch(kernels.rk_error, dim=y.size,
                      inputs=[y, y1, k[0], k[2], k[3], k[4], k[5], k[6], e, sc(hs), sc(atol), sc(rtol)],
                      outputs=[w], device=dev)
            return norm(w, free_count)

        def accept():
            wp.copy(y, y1)
            wp.copy(k[0], k[6])  # FSAL: the last stage is f at the new state

        return _Internal(lambda: y, k[0], w, attempt, accept, lambda t0, interval: interval)

    def _worst_particle(self, system, w) -> int:
        comp = int(np.argmax(np.nan_to_num(w.numpy(), nan=np.inf)))  # w: one term per state component
        return (comp % (3 * system.particle_count)) // 3
