"""What the embedded Runge-Kutta pairs (Dormand-Prince 5(4) and 8(5,3)) share: tolerances per precision,
the reference path's stages over a tableau, the fast path's fused internal steps (:class:`FusedSteps`)
and SciPy's step-size controller (:class:`AdaptiveRungeKutta`). ``rk45.py`` and ``dop853.py`` give
the tableaus and the error norms; their kernels are ``kernels/solvers/embedded.py``'s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import warp as wp

from .. import validate
from ..errors import InstabilityError, SceneError
from ..kernels import fused as fused_kernels
from ..kernels.modules import one_module
from ..kernels.solvers import embedded as kernels
from ..kernels.modules import typed_launch
from .base import Solver

__all__ = ["AdaptiveRungeKutta", "DEFAULT_TOLERANCES", "RESOLUTION", "check_tolerances", "resolve_tolerances",
           "stability_polynomial", "free_components", "FusedSteps", "StepControl"]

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
    big = float(np.finfo(precision.np_dtype).max)
    for what, value in (("rtol", rtol), ("atol", atol)):
        if value > big:  # in the precision it is inf: inf * 0 makes the error norm NaN, every step rejected
            raise SceneError(f"{name}: {what}={value:g} is beyond {precision.name}'s range (|value| <= {big:.3g}): "
                             f"give a tolerance within it")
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

    Each stage is one launch of a kernel generated for the scene (``kernels/solvers/embedded.py``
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
        method: The pair's :class:`particledyn.kernels.solvers.embedded.Method` (its FSAL stage, the
            tableau's layout and non-zero pattern).
        a, e: The tableau's device arrays (the stage kernels' layout). c: The stage times as
            fractions of h [stages + 1] (float64; c[stages] = 1: the FSAL stage at t + h).
        w: The error terms' array that the last stages write (RK45: flat [dim], written through its
            3-vector view; DOP853: [2n] of vec2). sums: A device array that the error terms are summed
            into inside the step (None: the caller sums ``w``).
        tolerances: (rtol, atol), baked into the recorded launches.

    Raises:
        NotFusable: a scene that the fast path cannot compose, or with forces without fused terms
            (their ``apply`` runs on the host between launches).
    """

    #: 3-vectors of padding after each row of the state and stage arrays.
    PAD = 16

    def __init__(self, system, method: kernels.Method, a, e, c, w, sums, tolerances):
        from ..fused import NotFusable

        comp = system.composition()
        if comp.external:
            raise NotFusable("forces without fused terms")
        p, dev, n = system.precision, system.device, system.particle_count
        self.system, self.comp, self.tolerances = system, comp, tuple(tolerances)
        self.cpu = dev.is_cpu
        ev = fused_kernels.evaluation(comp, p, self.cpu)
        with one_module(f"embedded_{method.last}", ev.key):  # (its kernels, made together: one module)
            self.kernel = fused_kernels.cached_kernel(kernels.make_fused_stage, ev, method)
            self.scatter = (fused_kernels.cached_kernel(fused_kernels.make_scatter_at_kernel, ev)
                            if self.cpu and comp.has_scatter else None)
        self.first_row = method.first_row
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
        out = [typed_launch(kernels.first_argument, dim=2 * n, inputs=[self.a, self.first_row, r0, y, self.vk, self.h],
                         outputs=[args[0]], device=dev, record_cmd=True).launch]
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


class StepControl:
    """The step-size controller of ``worlds`` worlds on a device: one launch of the method's control
    kernel (``kernels/solvers/embedded.py`` ``rk45_control`` / ``dop853_control``: the error norm
    from each world's sums of error terms, then ``step_control``) over the worlds' rows. The solo
    solver runs it with one world, a batch with a thread a world, on the device that steps them:
    the same compiled arithmetic, so a world's step sizes are the same alone and in a batch.

    Args:
        solver: The :class:`AdaptiveRungeKutta` (its kernel, safety, factors and exponent).
        device: Where the worlds' sums live.
        worlds: How many worlds (rows).
    """

    def __init__(self, solver, device, worlds: int):
        self.kernel, self.device, self.worlds = solver.control_kernel, device, int(worlds)
        self.params = [wp.float64(v) for v in (solver.safety, solver.min_factor, solver.max_factor,
                                               -1.0 / (solver.error_order + 1))]
        self.ctl_in = wp.zeros((self.worlds, len(kernels.CONTROL_IN)), dtype=wp.float64, device=device)
        self.ctl_out = wp.zeros((self.worlds, len(kernels.CONTROL_OUT)), dtype=wp.float64, device=device)
        cpu = wp.get_device(device).is_cpu
        # the host writes the inputs through a NumPy view: of the array itself on the CPU, else of a host
        # array copied over (pageable memory: reusable as soon as the copy returns)
        self._host = None if cpu else wp.zeros_like(self.ctl_in, device="cpu")
        self.host_in = (self.ctl_in if cpu else self._host).numpy()
        self.host_out = self.ctl_out.numpy() if cpu else None

    def __call__(self, sums: wp.array, free_count: int, h, hs, final, rejected, going) -> tuple:
        """(err, accepted, h1), each shape [worlds] float64 (accepted: 1.0 or 0.0; rows where ``going``
        is 0 are left as they were) after an attempt of sizes ``hs`` [s] from step sizes ``h`` [s],
        ``final`` where the attempt ends the outer step, ``rejected`` where the last attempt was
        rejected; ``sums``: each world's sums of error terms on the device, shape [worlds]."""
        cols = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (h, hs, final, rejected, going)))
        self.host_in[:] = np.stack(cols, axis=-1)  # (a row for every world where all are scalars)
        if self._host is not None:
            wp.copy(self.ctl_in, self._host)
        typed_launch(self.kernel, dim=self.worlds, inputs=[wp.float64(free_count), *self.params, sums, self.ctl_in],
                     outputs=[self.ctl_out], device=self.device)
        out = self.host_out.copy() if self._host is None else self.ctl_out.numpy()  # (numpy(): the one read)
        return out[:, 0], out[:, 1], out[:, 2]


class _Internal(NamedTuple):
    """One embedded method's internal steps on one system, for the shared controller."""
    y: object  # a callable: the current state buffer
    f0: object  # the buffer holding f(y) (the first stage)
    w: object  # the error terms of the last attempt (for the failure message)
    attempt: object  # attempt(t, h, free_count) -> the device array [1] of its error sums (None when not adaptive)
    accept: object  # accept(): y <- the attempt's solution, f0 <- its last stage (FSAL)
    first: object  # first(t0, interval) -> the first internal step [s]


class AdaptiveRungeKutta(Solver):
    """What the embedded Dormand-Prince solvers share: tolerances per precision, the fast path's
    internal steps (:class:`FusedSteps`) and SciPy's step-size controller (``RungeKutta._step_impl``).

    A step of error norm err < 1 is accepted and the next is h * min(max_factor, safety err^(-1 /
    (error_order + 1))), not growing right after a rejection; a rejected step retries at h *
    max(min_factor, safety err^(...)). ``step(system, dt)`` lands exactly on dt (a step cut short
    to do so keeps the step size it had). Subclasses give the method: ``last`` (the FSAL stage),
    ``_internal`` (its stages and error norm on a system), ``_make_fused`` (its fused stages) and
    ``_worst_particle``.
    Attributes:
        accepted_steps, rejected_steps: Internal step counts so far.
        step_size: The internal step size [s] the next step starts from, on the system and at the time the last step
            ended (None before the first; elsewhere the first step is estimated afresh).
        rtol, atol: The tolerances in use (None before the first step when not given).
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

    @validate.keywords()
    def __init__(self, *, rtol: float | None = None, atol: float | None = None, max_steps: int = 100_000,
                 adaptive: bool = True):
        super().__init__()
        self._given = check_tolerances(self.name, rtol, atol)
        # (int() ran 1.5 as 1 step and bool() took "no" as True, in silence)
        self.max_steps = validate.count(max_steps, f"{self.name}: max_steps", minimum=1)
        self.adaptive = validate.boolean(adaptive, f"{self.name}: adaptive")
        if not self.adaptive:  # the method's own stability region (|R(z)| <= 1 on the axes)
            self.stability_limit, self.damping_limit = self.fixed_limits
        self._rtol, self._atol = self._given
        self._resolved_for = None
        self.accepted_steps = 0
        self.rejected_steps = 0
        self.step_size = None
        self._step_for = None  # (system uid, the time [s] its last step ended): where step_size carries over
        self._cache = None   # (system id, state_version, time, fused steps) for which f0 holds f(y)
        self._coeffs = None  # (device, precision) -> the tableau's device arrays
        self._fast = None    # (system and tolerances, FusedSteps or None): the fast path's internal steps
        self._work = None    # (system id, dim, precision) -> the reference path's work arrays
        self._control = None  # the one-world StepControl

    def __repr__(self) -> str:
        tol = ", ".join(f"{k}={v:g}" if v is not None else f"{k}=default" for k, v in (("rtol", self.rtol),
                                                                                        ("atol", self.atol)))
        return f"{type(self).__name__}({tol}{'' if self.adaptive else ', adaptive=False'})"

    # (set after construction: checked as the constructor checks them, and given: every system and pd.Batch then
    # resolves them again, the fast path's steps made again)
    @property
    def rtol(self) -> float | None:
        """The relative tolerance: as given (None: the precision's default) until resolved for a system."""
        return self._rtol

    @rtol.setter
    def rtol(self, value) -> None:
        self._given = check_tolerances(self.name, value, self._given[1])
        self._rtol, self._resolved_for = self._given[0], None

    @property
    def atol(self) -> float | None:
        """The absolute tolerance [state units]: as given (None: the precision's default) until resolved."""
        return self._atol

    @atol.setter
    def atol(self, value) -> None:
        self._given = check_tolerances(self.name, self._given[0], value)
        self._atol, self._resolved_for = self._given[1], None

    def settings(self) -> tuple:
        """The tolerances as given, max_steps and adaptive: a stepper made with others is made again."""
        return (*self._given, self.max_steps, self.adaptive)

    def tolerances(self, system) -> tuple[float, float]:
        """The (rtol, atol) used on ``system``: resolved for its precision on first meeting it."""
        key = (id(system), system.precision.name)
        if self._resolved_for != key:
            y = np.abs(system.get_state().numpy())[free_components(system)]
            self._rtol, self._atol = resolve_tolerances(self.name, *self._given, system.precision,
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

    #: The FSAL stage's index: the stages are k_0 .. k_last (k_last = f(y1) is the next step's k_0).
    last = 0

    def workspace(self, system, vectors: bool) -> tuple:
        """The reference path's arrays on ``system``: (y, y1, arg, k, rows, views). y, y1 and the stage
        argument are flat [dim]; the stages are the rows of k [last + 1, dim] (``rows``: each a flat
        [dim] view, for deriv_eval); ``views``: (y, y1, arg, k) as the reference kernels see them, the
        arrays themselves or (``vectors``) their 3-vector views ([2n], k [last + 1, 2n])."""
        key = (id(system), system.dim, system.precision.name)
        if self._work is None or self._work[0] != key:
            y, y1, arg = self.buffers(system, 3)
            p, dev, m, count = system.precision, system.device, 2 * system.particle_count, self.last + 1
            k = wp.empty((count, system.dim), dtype=p.scalar, device=dev)
            views = (y, y1, arg, k)
            if vectors:
                views = tuple(wp.array(ptr=a.ptr, dtype=p.vec3, shape=shape, device=dev, copy=False)
                              for a, shape in ((y, (m,)), (y1, (m,)), (arg, (m,)), (k, (count, m))))
            self._work = (key, (y, y1, arg, k, [k[j] for j in range(count)], views))
        return self._work[1]

    def reference_stages(self, system, a: wp.array, c, work: tuple, t: float, h: float) -> None:
        """One Runge-Kutta step of size h [s] from (y, t) on the reference path (k_0 = f(y) given): for
        s = 1 .. last, stage s's argument y + h sum_j a_sj k_j (rk_stage, tableau row s; the last is
        the solution y1) and k_s = f of it at t + c_s h. ``a``: the tableau [last + 1, last] on the
        device; ``work``: :meth:`workspace`'s arrays."""
        y, y1, arg, k, rows, (vy, vy1, varg, vk) = work
        hs = system.scalar(h)
        for s in range(1, self.last + 1):
            target, flat = (vy1, y1) if s == self.last else (varg, arg)
            typed_launch(kernels.rk_stage, dim=vy.size, inputs=[a, s, s, vy, vk, hs], outputs=[target],
                      device=system.device)
            self.evaluate(system, flat, t + c[s] * h, rows[s])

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
            # the step size carries over only where this solver left this system (another system, or one set back,
            # starts from the first step's estimate, as a fresh solver: it carried the other run's size, other bits)
            resumed = self.step_size is not None and self._step_for == (system.uid, t0)
            h = self.step_size if resumed else run.first(t0, dt)
            given = getattr(self, "first_step", None)
            floor = 4.0 * np.finfo(np.float64).eps * max(abs(t0), dt)  # (the smallest step it takes: below)
            if not resumed and given is not None and given <= floor:  # (it failed, blaming the tolerances)
                raise SceneError(f"{self.name}: first_step = {given:g} s is at or below the smallest internal step it "
                                 f"takes at t = {t0:g} s with dt = {dt:g} s ({floor:.3g} s: 4 float64 eps of "
                                 f"max(|t|, dt)): give a larger first_step, or None to let it choose")
            control = self.controller(system)
            elapsed, attempts, rejected = 0.0, 0, False
            while elapsed < dt:
                final = elapsed + h * (1.0 + 1e-8) >= dt  # no sliver of a step left over
                hs = dt - elapsed if final else h
                t = t0 + elapsed
                sums = run.attempt(t, hs, free_count)
                attempts += 1
                _, ok, h1 = control(sums, free_count, h, hs, final, rejected, 1.0)
                h = float(h1[0])  # a step cut short at dt keeps its own size
                if ok[0] != 0.0:
                    run.accept()
                    self.accepted_steps += 1
                    elapsed = dt if final else elapsed + hs
                    rejected = False
                else:
                    self.rejected_steps += 1
                    rejected = True
                if elapsed < dt and (attempts >= self.max_steps
                                     or h <= 4.0 * np.finfo(np.float64).eps * max(abs(t), dt)):
                    self._fail(system, run.w, attempts, h, t)
            self.step_size, self._step_for = h, (system.uid, t0 + dt)
        system.set_state(run.y())
        self._cache = (id(system), system.state_version, t0 + dt, fast)

    #: The controller's kernel (kernels/solvers/embedded.py): the method's error norm, then step_control.
    control_kernel = None

    def controller(self, system) -> StepControl:
        """The one-world :class:`StepControl` on ``system``'s device (made once per device)."""
        if self._control is None or self._control.device != system.device:
            self._control = StepControl(self, system.device, 1)
        return self._control

    def _fail(self, system, w, attempts, h, t) -> None:
        particle = self._worst_particle(system, w)
        raise InstabilityError(
            f"{self.name}: could not meet rtol={self.rtol:g}, atol={self.atol:g} at step {system.step_count} "
            f"(t = {t:.6g} s): {attempts} internal steps, step size down to {h:.3g} s; largest error at particle "
            f"{particle}; loosen the tolerances or use implicit-euler for stiff systems",
            step=system.step_count, time=t, particle=particle)
