"""The particle system: Witkin's solver interface over Warp arrays.

A solver sees only ``dim``, ``get_state``, ``set_state`` and ``deriv_eval`` (plus the documented
state layout ``[x_0 .. x_{n-1}, v_0 .. v_{n-1}]``); forces see only positions, velocities, time
and the force accumulator.
"""

from __future__ import annotations


import itertools
import threading
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from . import validate
from .errors import SceneError
from .kernels import system as kernels
from .kernels.modules import typed_launch
from .precision import Precision
from .watchdog import GoodState, beyond_at_start, blowup_error, blown_up_component, first_blown_up, singular_field

if TYPE_CHECKING:
    from .fused import FusedDerivative

__all__ = ["ParticleSystem"]

_uids = itertools.count(1)


class ParticleSystem:
    """Particles in phase space, their force objects and colliders, on one device.

    Built by :meth:`particledyn.Builder.build`; not constructed directly.

    Model (static) arrays: ``mass``, ``inv_mass`` and ``free`` (1 for a free particle, 0 for a
    nailed one), each shape [particle_count]. State: the flat phase-space vector of length ``dim``
    and ``time`` [s].
    """

    def __init__(self, *, positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray,
                 nailed: np.ndarray, forces: list, colliders: list, device, precision: Precision,
                 triangles: np.ndarray | None = None):
        self.device = device
        self.precision = precision
        self._time_max = float(np.finfo(precision.np_dtype).max)  # (deriv_eval: t checked against it)
        #: A number no other system of this process has (caches key on it: an id() can be reused).
        self.uid = next(_uids)
        n = len(positions)
        self.particle_count = n
        p = precision
        free = (~nailed).astype(np.float64)
        inv_mass = np.where(nailed, 0.0, 1.0 / np.where(nailed, 1.0, masses))
        self.mass = wp.array(np.where(nailed & ~np.isfinite(masses), 0.0, masses), dtype=p.scalar, device=device)
        self.inv_mass = wp.array(inv_mass, dtype=p.scalar, device=device)
        self.free = wp.array(free, dtype=p.scalar, device=device)
        self._nailed = nailed.copy()
        self._nailed_idx = wp.array(np.flatnonzero(nailed).astype(np.int32), dtype=wp.int32, device=device)
        self._masses = masses.copy()
        #: Triangles of cloth surfaces [count, 3] (for recorders), or None.
        self.triangles = triangles

        y = np.concatenate([positions, np.where(nailed[:, None], 0.0, velocities)]).reshape(-1)
        self._y = wp.array(y, dtype=p.scalar, device=device)
        self._f = wp.zeros(n, dtype=p.vec3, device=device)
        self._ydot = wp.zeros(6 * n, dtype=p.scalar, device=device)
        self._views = {}
        self._scratch = {}
        # the diagnostics' scratch arrays are shared: a recorder's logging thread computes energies too
        self._diagnostics_lock = threading.RLock()
        self._bad = wp.zeros(1, dtype=wp.int32, device=device)
        self._last_dt = 0.0

        self.time = 0.0  # (a property: checked)
        #: Steps taken by solvers.
        self.step_count = 0
        #: Counts calls of deriv_eval (force evaluations).
        self.eval_count = 0
        self.watchdog_every = 1  # (a property: checked)
        self.blowup_limit = 1.0e12  # (a property: checked)
        self._version = 0
        #: Changes when forces, colliders or their arrays are replaced (the fast path rebuilds).
        self.model_version = 0
        self._steppers = {}
        self._comp = None  # (model_version, the composition)
        self._fast: FusedDerivative | None = None  # the fast path's Deriv Eval (particledyn.fused)
        self._nail_version = 0
        self._param_version = 0
        self._bounds = {}
        self._preflights = {}
        self.check_stability = True  # (a property: checked)
        self._in_step = False  # between begin_step and end_step: the watchdog checks set_state
        self._good: GoodState | None = None  # the state at the last passed watchdog check

        self.forces = [f.bind(self) for f in forces]
        self.colliders = [c.bind(self) for c in colliders]
        # The start of the current step, for the colliders' response: x0, v0 and the applied
        # (non-contact) acceleration a0 (allocated only for scenes with colliders).
        self._start = ([wp.empty(n, dtype=p.vec3, device=device) for _ in range(3)] if self.colliders else None)

    @property
    def time(self) -> float:
        """Simulated time [s] (a finite number; the solvers advance it)."""
        return self._time

    @time.setter
    def time(self, value) -> None:
        self._time = self._check_time(value, "time")  # (a NaN, inf, "5" or 1e39 in float32 was kept: the clock NaN)

    @property
    def watchdog_every(self) -> int:
        """Check the state for NaN/Inf every this many steps (an integer >= 0; 0 disables the watchdog)."""
        return self._watchdog_every

    @watchdog_every.setter
    def watchdog_every(self, value) -> None:
        self._watchdog_every = validate.count(value, "watchdog_every")  # (-1 or 1.5 ran unchecked)

    @property
    def check_stability(self) -> bool:
        """Refuse, before the first step, a dt beyond the solver's estimated stability limit (True or False)."""
        return self._check_stability

    @check_stability.setter
    def check_stability(self, value) -> None:
        self._check_stability = validate.boolean(value, "check_stability")  # ("no" was truthy)

    @property
    def blowup_limit(self) -> float:
        """A state component beyond this magnitude counts as a blow-up [m, m/s] (finite, > 0)."""
        return self._blowup_limit

    @blowup_limit.setter
    def blowup_limit(self, value) -> None:
        limit = validate.positive(value, "blowup_limit")  # (a NaN made every state a blow-up)
        validate.in_range(limit, self.precision, None, "blowup_limit")  # (1e39 was inf in float32: inf passed)
        self._blowup_limit = limit

    # --- Witkin's solver interface ---------------------------------------------------------

    @property
    def dim(self) -> int:
        """Dim(State): length of the phase-space vector, 6 * particle_count."""
        return 6 * self.particle_count

    def get_state(self, out: wp.array | None = None) -> wp.array:
        """Returns a copy of the phase-space state [x, v], shape [dim], as a Warp array.

        Args:
            out: Optional array of shape [dim] (same dtype and device) to copy into.
        """
        if out is None:
            return wp.clone(self._y)
        self._check_flat(out, "get_state: out")
        wp.copy(out, self._y)
        return out

    def _check_flat(self, flat, what: str) -> None:
        """Refuses anything but a contiguous Warp array of dim scalars in the precision, on the device
        (a strided slice was read and written through its pointer as if contiguous: other memory, in
        silence; a longer ``out`` was filled only in part)."""
        if not isinstance(flat, wp.array):
            raise SceneError(f"{what}: expected a Warp array (a {self.precision.name} state of length {self.dim} "
                             f"on {self.device}), got {type(flat).__name__}")
        if flat.size != self.dim or flat.dtype is not self.precision.scalar or flat.device != self.device:
            raise SceneError(f"{what}: expected a {self.precision.name} state of length {self.dim} on {self.device}, "
                             f"got {getattr(flat.dtype, '__name__', flat.dtype)}[{flat.size}] on {flat.device}")
        if not flat.is_contiguous:
            raise SceneError(f"{what}: the array is not contiguous (strides {flat.strides}): "
                             f"pass a copy (wp.clone) or a contiguous array")

    def _check_layout(self, shape: tuple) -> None:
        """Refuses a state of the right size in another layout than flat [dim], [2n, 3] or [2, n, 3]
        (rows [x_i, v_i] of shape (n, 6) would be read as [x_2i, x_2i+1], in silence)."""
        n = self.particle_count
        if len(shape) > 1 and tuple(shape) not in ((2 * n, 3), (2, n, 3)):
            raise SceneError(f"set_state: state has shape {tuple(shape)}; the layout is flat [dim] = [{self.dim}], "
                             f"[2n, 3] = [{2 * n}, 3] or [2, n, 3]: positions, then velocities")

    def set_state(self, state) -> None:
        """Sets the phase-space state from a Warp or NumPy array, flat [dim], [2n, 3] or [2, n, 3]
        (positions, then velocities; another shape of dim values is refused).

        Nailed particles keep a zero velocity. A state with a NaN, an infinity or a value beyond the
        precision's range is refused (SceneError); inside a solver's step (between ``begin_step``
        and ``end_step``) the watchdog checks the solver's states instead (InstabilityError).
        """
        if isinstance(state, wp.array):
            values = state.size * getattr(state.dtype, "_length_", 1)
            if values != self.dim:
                raise SceneError(f"set_state: state has {values} values, the system needs dim = {self.dim}")
            self._check_layout(state.shape + ((3,) if getattr(state.dtype, "_length_", 1) == 3 else ()))
            if state.dtype is self.precision.scalar and state.device == self.device and state.is_contiguous:
                if state.ptr != self._y.ptr:
                    if not self._in_step:
                        validate.finite_state(state, "set_state", self.particle_count)
                    wp.copy(self._y, state.flatten() if state.ndim > 1 else state)
            else:
                a = state.numpy()
                validate.finite_state(a, "set_state", self.particle_count, self.precision)
                self._y.assign(np.asarray(a, dtype=self.precision.np_dtype).reshape(-1))
        else:
            a = validate.state_values(state, "set_state: state")
            if a.size != self.dim:
                raise SceneError(f"set_state: state has {a.size} values, the system needs dim = {self.dim}")
            self._check_layout(a.shape)
            validate.finite_state(a, "set_state", self.particle_count, self.precision)
            self._y.assign(a.reshape(-1).astype(self.precision.np_dtype))
        if self._nailed_idx.size:
            typed_launch(kernels.zero_at, dim=self._nailed_idx.size, inputs=[self._nailed_idx],
                      outputs=[self._v_view()], device=self.device)
        self._version += 1

    def deriv_eval(self, state: wp.array | None = None, t: float | None = None,
                   out: wp.array | None = None) -> wp.array:
        """Deriv Eval: returns [v, f/m], shape [dim], for ``state`` at time ``t``.

        Runs the notes' loop, each phase a kernel over whole arrays: clear the force
        accumulators, accumulate every force object (and contact forces), gather.

        Args:
            state: Phase-space state, shape [dim]; the system's own state if None.
            t: Time [s]; the system's time if None.
            out: Array of shape [dim] to write into; an internal buffer if None (overwritten by
                the next call).
        """
        x, v = self.views(self._y if state is None else state, "deriv_eval: state")
        t = self.time if t is None else self._check_time(t, "deriv_eval: t")
        out = self._ydot if out is None else out
        xdot, vdot = self.views(out, "deriv_eval: out")  # checked before any force runs
        self._check_apart(out, state, "deriv_eval")
        self.clear_forces()
        self.accumulate_forces(x, v, t)
        self.gather(v, xdot, vdot)
        self.eval_count += 1
        return out

    def _check_apart(self, out: wp.array, state: wp.array | None, what: str) -> None:
        """Refuses an ``out`` whose memory overlaps the system's state or ``state`` (both flat [dim],
        checked by ``views``): the derivative was written over the state, in silence."""
        span = self.dim * wp.types.type_size_in_bytes(self.precision.scalar)
        for other, name in ((self._y, "the system's own state"), (state, "state")):
            if other is not None and abs(out.ptr - other.ptr) < span:
                raise SceneError(f"{what}: out overlaps {name} (the derivative would overwrite it): "
                                 f"pass a separate array, or out=None for the internal buffer")

    def _check_time(self, t, what: str) -> float:
        """``t`` if a finite number the precision holds, named ``what`` if not (a NaN, inf or 1e39 in float32
        made every time-dependent force NaN, in silence; "1.0" was a RuntimeError or coerced)."""
        if type(t) is float and -self._time_max <= t <= self._time_max:
            return t
        t = validate.finite(t, what)
        validate.in_range(t, self.precision, None, what)
        return t

    def derivative(self, state: wp.array | None = None, t: float | None = None,
                   out: wp.array | None = None) -> wp.array:
        """The fast path's Deriv Eval: the same [v, f/m] as :meth:`deriv_eval`, from one kernel
        generated for the scene's forces and colliders (particledyn.fused), reading x and v once
        (on the CPU, one more launch first: the springs' scatter pass; both replayed from a Warp CPU
        graph recorded per (state, out) pair). Same arguments as ``deriv_eval``; bit-identical to it
        where the arithmetic is the same (the CPU), equal to rounding otherwise. Forces without
        fused terms run their ``apply`` into an extra array.
        """
        fast = self.fused_derivative()
        if fast is None:  # a collider without fused terms: the Witkin loop
            return self.deriv_eval(state, t, out)
        state = self._y if state is None else state
        t = self.time if t is None else self._check_time(t, "derivative: t")
        out = self._ydot if out is None else out
        x, v = self.views(state, "derivative: state")
        xdot, vdot = self.views(out, "derivative: out")
        self._check_apart(out, state, "derivative")
        fast(x, v, t, xdot, vdot)
        self.eval_count += 1
        return out

    def fused_derivative(self):
        """The :class:`particledyn.fused.FusedDerivative` that :meth:`derivative` calls (made, or made
        again after a model change, on first use), or None where the scene does not compose (a
        collider without fused terms)."""
        fast, comp = self._fast, self._comp
        if fast is not None and comp is not None and comp[0] == self.model_version and fast.comp is comp[1]:
            return fast
        from .fused import FusedDerivative, NotFusable

        try:
            comp = self.composition()
        except NotFusable:
            return None
        if self._fast is None or self._fast.comp is not comp:
            self._fast = FusedDerivative(self, comp)
        return self._fast

    def composition(self):
        """The scene's generated fast-path code (:class:`particledyn.fused.Composition`), made once
        per model version."""
        from .fused import compose

        if self._comp is None or self._comp[0] != self.model_version:
            self._comp = (self.model_version, compose(self))
        return self._comp[1]

    # --- the three phases --------------------------------------------------------------------

    def clear_forces(self) -> None:
        """Phase 1: zero the force accumulators."""
        typed_launch(kernels.clear_forces, dim=self.particle_count, outputs=[self._f], device=self.device)

    def accumulate_forces(self, x: wp.array, v: wp.array, t: float) -> None:
        """Phase 2: invoke each force object, then the colliders' contact forces."""
        for force in self.forces:
            force.apply(self, x, v, t, self._f)
        for collider in self.colliders:
            collider.apply_contact(self, x, v, t, self._f)

    def gather(self, v: wp.array, xdot_out: wp.array, vdot_out: wp.array) -> None:
        """Phase 3: copy v and f/m into the derivative."""
        typed_launch(kernels.gather, dim=self.particle_count, inputs=[self.inv_mass, self.free, v, self._f],
                  outputs=[xdot_out, vdot_out], device=self.device)

    @property
    def forces_accumulated(self) -> wp.array:
        """The force accumulator [N], shape [particle_count] of vec3 (valid after deriv_eval)."""
        return self._f

    # --- Jacobians: Baraff & Witkin's extension of the solver interface (implicit solvers) ----
    # An implicit solver needs df/dx and df/dv, not as matrices but as products and 3x3 diagonal
    # blocks. The system loops over the forces that have Jacobians (force.has_jacobian); the others
    # are explicit for implicit solvers (in the forces, not in the matrix).

    def jacobian_product(self, state: wp.array, p: wp.array, kx: float, kv: float, out: wp.array) -> wp.array:
        """Adds (kx df/dx + kv df/dv) p to ``out``, the Jacobians taken at the phase-space ``state``.

        Args:
            state: Phase-space state, shape [dim] (the layout of ``get_state``).
            p: The vector multiplied, shape [particle_count] of vec3.
            kx, kv: Weights of the position [N/m] and velocity [N s/m] Jacobians (a backward Euler
                step of h uses kx = -h^2, kv = -h).
            out: Accumulator, shape [particle_count] of vec3; only added to (returned).
        """
        x, v = self.views(state, "jacobian_product: state")
        self._check_rows(p, self.precision.vec3, "jacobian_product: p")
        self._check_rows(out, self.precision.vec3, "jacobian_product: out")
        for force in self.forces:
            if force.has_jacobian:
                force.add_jacobian_product(self, x, v, p, kx, kv, out)
        return out

    def _check_rows(self, a, dtype, what: str) -> None:
        """Refuses anything but a Warp array of ``dtype``, shape [particle_count], on the device (a
        shorter one was read beyond its end by the kernels: garbage, or as ``out`` the heap corrupted)."""
        if not isinstance(a, wp.array) or a.dtype is not dtype or a.shape != (self.particle_count,) \
                or a.device != self.device:
            got = (f"{getattr(a.dtype, '__name__', a.dtype)}{list(a.shape)} on {a.device}" if isinstance(a, wp.array)
                   else type(a).__name__)
            raise SceneError(f"{what}: expected a Warp array of {dtype.__name__}, shape [{self.particle_count}] "
                             f"(particle_count), on {self.device}; got {got}")

    def jacobian_diagonal(self, state: wp.array, kx: float, kv: float, out: wp.array) -> wp.array:
        """Adds the particles' 3x3 diagonal blocks of (kx df/dx + kv df/dv) at ``state`` to ``out``,
        shape [particle_count] of mat33 (for block-Jacobi preconditioners); returns ``out``."""
        x, v = self.views(state, "jacobian_diagonal: state")
        self._check_rows(out, self.precision.mat33, "jacobian_diagonal: out")
        for force in self.forces:
            if force.has_jacobian:
                force.add_jacobian_diagonal(self, x, v, kx, kv, out)
        return out

    def system_matrix(self, state: wp.array, kx: float, kv: float, km: float = 1.0):
        """The assembled system matrix A = km M + kx df/dx + kv df/dv at ``state``, filtered by the nails
        (particledyn/assembly.py): a :class:`particledyn.assembly.SystemMatrix` whose ``matrix`` is a
        ``warp.sparse`` BSR matrix of 3x3 blocks (fixed pattern, refilled in place by each call), or
        None if a force with a Jacobian does not give its couplings (``Force.jacobian_couplings``)."""
        from .assembly import system_matrix

        return system_matrix(self, state, kx, kv, km)

    def jacobian_terms(self) -> list | None:
        """The fast path's Jacobian terms of the forces that have Jacobians, in force order (each
        force's ``jacobian_terms``: the functions its ``add_jacobian_*`` kernels call), or None if
        one of them has no terms (the implicit step then runs on the reference path)."""
        terms = []
        for force in self.forces:
            if force.has_jacobian:
                got = force.jacobian_terms(self)
                if got is None:
                    return None
                terms += list(got)
        return terms

    # --- views and helpers -------------------------------------------------------------------

    def views(self, flat: wp.array, what: str = "state") -> tuple[wp.array, wp.array]:
        """(x, v) views of a flat phase-space array: two vec3 arrays of shape [particle_count]."""
        key = (getattr(flat, "ptr", None), getattr(flat, "size", None))
        hit = self._views.get(key)
        if hit is not None and hit[0] is flat and flat.size == self.dim:  # (checked when it was cached)
            return hit[1], hit[2]
        self._check_flat(flat, what)
        n = self.particle_count
        both = wp.array(ptr=flat.ptr, dtype=self.precision.vec3, shape=(2 * n,), device=self.device, copy=False)
        if len(self._views) > 32:
            self._views.clear()
        hit = self._views[key] = (flat, both[:n], both[n:])
        return hit[1], hit[2]

    @property
    def x(self) -> wp.array:
        """The current positions [m]: a device view of the state, shape [particle_count] of vec3."""
        return self.views(self._y)[0]

    @property
    def v(self) -> wp.array:
        """The current velocities [m/s]: a device view of the state, shape [particle_count] of vec3."""
        return self.views(self._y)[1]

    def _x_view(self) -> wp.array:
        return self.x

    def _v_view(self) -> wp.array:
        return self.v

    def scalar(self, value: float):
        """``value`` as the system's scalar type (for kernel arguments)."""
        return self.precision.scalar(value)

    def scratch_scalars(self, name: str, count: int) -> wp.array:
        """A reusable device array of ``count`` scalars (diagnostics, not the hot path)."""
        a = self._scratch.get(name)
        if a is None or a.size != count:
            a = wp.empty(count, dtype=self.precision.scalar, device=self.device)
            self._scratch[name] = a
        return a

    def sum(self, values: wp.array) -> float:
        """Sum of a scalar device array, as a Python float (synchronizes)."""
        if values.size == 0:
            return 0.0
        if self.device.is_cpu:  # the array is host memory: NumPy's pairwise sum, in float64 (~10x faster)
            return float(np.sum(values.numpy(), dtype=np.float64))
        return float(wp.utils.array_sum(values))

    # --- user-facing accessors -----------------------------------------------------------------

    def positions(self) -> np.ndarray:
        """Particle positions [m], a fresh NumPy array of shape [particle_count, 3]."""
        return np.array(self._x_view().numpy(), copy=True)

    def velocities(self) -> np.ndarray:
        """Particle velocities [m/s], a fresh NumPy array of shape [particle_count, 3]."""
        return np.array(self._v_view().numpy(), copy=True)

    @property
    def masses(self) -> np.ndarray:
        """Particle masses [kg], shape [particle_count] (nailed ones as given)."""
        return self._masses.copy()

    @property
    def nailed(self) -> np.ndarray:
        """Boolean mask of nailed particles, shape [particle_count]."""
        return self._nailed.copy()

    def kinetic_energy(self, v: wp.array | None = None) -> float:
        """Kinetic energy [J] of the free particles, at velocities ``v`` (vec3 [particle_count] on the
        system's device; the current ones if None)."""
        if v is None:
            v = self._v_view()
        else:
            self._check_rows(v, self.precision.vec3, "kinetic_energy: v")
        with self._diagnostics_lock:
            e = self.scratch_scalars("energy", self.particle_count)
            typed_launch(kernels.kinetic_energy, dim=self.particle_count, inputs=[self.mass, self.free, v],
                      outputs=[e], device=self.device)
            return self.sum(e)

    def potential_energy(self, x: wp.array | None = None) -> float:
        """Potential energy [J] of the conservative forces (gravity, springs, angle springs, attractors),
        at positions ``x`` (vec3 [particle_count] on the system's device; the current ones if None)."""
        if x is None:
            x = self._x_view()
        else:
            self._check_rows(x, self.precision.vec3, "potential_energy: x")
        with self._diagnostics_lock:
            return float(sum(f.potential_energy(self, x) for f in self.forces))

    def energy(self) -> float:
        """Total mechanical energy [J]: kinetic plus potential."""
        return self.kinetic_energy() + self.potential_energy()

    # --- stability ---------------------------------------------------------------------------

    def omega_max(self) -> float:
        """Gershgorin bound on the highest angular frequency [rad/s]: sqrt(max_i 2 S_i / m_i).

        S_i is the summed stiffness that the force objects report for particle i; nailed
        particles are excluded.
        """
        return self._bound("omega_max", lambda: self._max_over_free(lambda f: f.stiffness_bound(self),
                                                                    lambda s: np.sqrt(2.0 * s)))

    def damping_rate_max(self) -> float:
        """Bound on the fastest velocity decay rate [1/s]: c_max = max_i D_i / m_i over free particles.

        D_i is the summed damping the force objects report for particle i (drag, wind, spring
        damping as Gershgorin row sums).
        """
        return self._bound("damping_max", lambda: self._max_over_free(lambda f: f.damping_bound(self), lambda s: s))

    def damping_floor(self) -> tuple[float, float]:
        """The least damping every mode is guaranteed: (c, r) with modal damping c + r omega^2.

        c [1/s]: the smallest viscous damping per mass (drag, wind) over free particles; r [s]: the
        smallest damping per stiffness (kd / ks) over the elastic elements (0 if any is undamped).
        """
        def floor():
            free = ~self._nailed
            if not free.any():
                return (0.0, 0.0)
            viscous = np.zeros(self.particle_count)
            ratios = []
            for force in self.forces:
                c = force.viscous_damping(self)
                if c is not None:
                    viscous += c
                r = force.stiffness_damping_ratio(self)
                if r is not None:
                    ratios.append(r)
            return (float(np.min(viscous[free] / self._masses[free])), float(min(ratios)) if ratios else 0.0)

        return self._bound("damping_floor", floor)

    def _max_over_free(self, bound, transform) -> float:
        total = np.zeros(self.particle_count)
        for force in self.forces:
            s = bound(force)
            if s is not None:
                total += s
        free = ~self._nailed
        if not free.any():
            return 0.0
        return float(np.max(transform(total[free] / self._masses[free])))

    def _bound(self, name: str, compute):
        # the bounds depend on the forces' parameters, the masses and the nails: cached until those change
        key = (name, self.model_version, self._nail_version, self._param_version)
        hit = self._bounds.get(key)
        if hit is None:
            hit = self._bounds[key] = compute()
        return hit

    def max_stable_dt(self, solver) -> float:
        """Estimated largest step [s] at which ``solver`` is stable (inf if unconditional, 0 if none):
        ``solver.max_stable_dt(system)``, from the bounds above (see solvers/stability.py)."""
        return float(validate.solver(solver, "max_stable_dt: solver").max_stable_dt(self))

    def preflight(self, solver, dt: float) -> None:
        """Refuses a step ``dt`` [s] beyond ``solver``'s estimated stability limit on this scene, before
        the first step (``check_stability = False`` opts out, for experiments).

        Raises:
            InstabilityError: ``solver.refusal``'s, naming dt, omega_max and the largest stable dt (or,
                when no dt is stable, the solvers that can run the scene).
            SceneError: a free particle so far from the origin that a step of dt would not move it
                (``validate.step_resolution``).
        """
        if not self.check_stability:
            return
        key = (type(solver), solver.stability_limit, float(dt), self.model_version,
               self._nail_version, self._param_version)
        if key in self._preflights:
            return
        # (a particle too far from the origin for its step to move it: SceneError, the scene's fault)
        # (gravity: constant, so the first step's velocity change is exact)
        accel = [a for a in (f.constant_acceleration() for f in self.forces) if a is not None]
        validate.step_resolution(self.positions(), self.velocities(), ~self._nailed, float(dt), self.precision,
                                 np.sum(accel, axis=0) if accel else None)
        limit = self.max_stable_dt(solver)
        if dt > limit:
            raise solver.refusal(self, dt, limit)
        if len(self._preflights) > 64:
            self._preflights.clear()
        self._preflights[key] = True

    # --- watchdog ----------------------------------------------------------------------------

    def check_finite(self) -> None:
        """Raises InstabilityError if any state component is NaN, Inf or beyond ``blowup_limit``.

        The state found good is remembered; after a blow-up the system goes back to it (the last
        good state: the previous check's, ``watchdog_every`` steps back at most).
        """
        particle = first_blown_up(self.free, self.x, self.v, self.scalar(self.blowup_limit), self._bad)
        if particle is None:
            self._remember_good()
            return
        component = blown_up_component(self.x, self.v, particle, self.blowup_limit)
        step, time = self.step_count, self.time
        good = self._restore_good()
        start = beyond_at_start(self.x, self.v, particle, self.blowup_limit)  # (the restored state)
        raise blowup_error(component, particle, step=step, time=time, good=good, start=start,
                           limit=self.blowup_limit, singular=singular_field(self.forces, self.x, particle, self.colliders, self.v,
                                                   self.time, self._last_dt))

    def _good_key(self) -> tuple:
        return (self.state_version, self.step_count, self.time)

    def _remember_good(self) -> None:
        if self._good is None:
            self._good = GoodState(wp.empty_like(self._y))
        good = self._good
        wp.copy(good.y, self._y)
        good.time, good.step, good.key = self.time, self.step_count, self._good_key()

    def _restore_good(self) -> str:
        if self._good is None:  # checked before any step: nothing earlier to go back to
            return "none: no step was taken"
        wp.copy(self._y, self._good.y)
        self.time, self.step_count = self._good.time, self._good.step
        self.mark_state_changed()
        return f"step {self.step_count}, t = {self.time:.6g} s"

    # --- hooks for solvers: what happens around a step ----------------------------------------

    def begin_step(self) -> None:
        """Called by solvers before a step: remembers the start of the step for the colliders (the
        positions, velocities and applied accelerations that their response works from), and, when
        the state is not the one the watchdog last found good (the first step, a set_state), that
        state as the last good one."""
        if self.watchdog_every and (self._good is None or self._good.key != self._good_key()):
            self._remember_good()
        self._in_step = True
        if self._start is not None:
            x0, v0, a0 = self._start
            wp.copy(x0, self.x)
            wp.copy(v0, self.v)
            self.applied_acceleration(x0, v0, self.time, a0)

    @property
    def step_start(self) -> tuple | None:
        """The start of the current step that the colliders respond from: positions [m], velocities
        [m/s] and applied accelerations [m/s^2] (each shape [particle_count] of vec3), or None
        without colliders. A solver may replace the accelerations with those its step applied
        (implicit Euler does, before ``end_step``)."""
        return self._start

    def applied_acceleration(self, x: wp.array, v: wp.array, t: float, out: wp.array) -> wp.array:
        """f/m of the force objects alone (no contact forces) at (x, v, t), 0 for nailed particles;
        shape [particle_count] of vec3 [m/s^2]."""
        self.clear_forces()
        for force in self.forces:
            force.apply(self, x, v, t, self._f)
        typed_launch(kernels.accelerations, dim=self.particle_count, inputs=[self.inv_mass, self.free, self._f],
                  outputs=[out], device=self.device)
        return out

    def end_step(self, dt: float) -> None:
        """Called by solvers after a step: advances time, lets colliders respond, runs the watchdog."""
        self._in_step = False
        if self._start is not None:  # at the step's start time (a moving shape's pose at t and t + dt)
            for collider in self.colliders:
                collider.respond(self, *self._start, dt)
        self._time += dt
        self._last_dt = float(dt)  # (the watchdog's account of a blow-up: the step from the last good state)
        self.step_count += 1
        if self.colliders:
            self._version += 1
        if self.watchdog_every and self.step_count % self.watchdog_every == 0:
            self.check_finite()

    def cancel_step(self) -> None:
        """Called by solvers whose step raised between ``begin_step`` and ``end_step``: the step did not
        happen (the state is the one before it)."""
        self._in_step = False

    # --- many steps ------------------------------------------------------------------------------

    def run(self, solver, dt: float, steps: int) -> None:
        """Advances ``steps`` steps of ``dt`` [s] with ``solver``: the one home of the step loop.

        The CLI, the examples, the recorder, the benchmarks and the interactive simulator step
        through this. It runs on the fast path (particledyn.stepper: kernels generated for the
        scene, device-resident time and watchdog, CUDA graph replay) where the solver has one,
        else the solver's own ``step``. The physics is the same as ``solver.step`` (the Witkin
        loop, kept as the reference): bit-identical where the arithmetic is the same, otherwise
        equal to rounding (tests/test_fastpath.py).

        Raises:
            InstabilityError: a blow-up (NaN, Inf or beyond ``blowup_limit``); the system then holds
                the last good state.
        """
        from .stepper import Stepper

        steps = validate.count(steps, "run: steps")
        # a stepper is kept only for a (solver, dt) that passed the checks below: a hit needs none
        try:
            stepper = self._steppers.get((solver, dt)) if type(dt) is float else None
        except TypeError:  # an unhashable "solver": the checks below name it
            stepper = None
        if stepper is None:
            key = (validate.solver(solver, "run: solver"), validate.time_step(dt, "run: time step dt"))
            stepper = self._steppers.get(key)
        settings = getattr(solver, "settings", tuple)()
        if stepper is not None and stepper.settings != settings:  # (the solver's options changed since it was made)
            stepper = None
            key = (solver, float(dt))
            self._steppers.pop(key, None)
        if stepper is None:
            if len(self._steppers) >= 4:
                self._steppers.pop(next(iter(self._steppers)))
            stepper = self._steppers[key] = Stepper(self, solver, dt)
            stepper.settings = settings
        end = self._time + steps * stepper.dt
        if not -self._time_max <= end <= self._time_max:  # (the clock went on to 1e39 in float32: kernels' t inf)
            raise SceneError(f"run: {steps} steps of {stepper.dt:g} s from t = {self._time:g} s end at t = {end:.3g} s, "
                             f"beyond {self.precision.name}'s range (|t| <= {self._time_max:.3g}): the forces' and "
                             f"colliders' clock would be inf; use precision='float64' or other units")
        validate.clock_resolution(end, stepper.dt, self.precision, f"run: {steps} steps of {stepper.dt:g} s",
                                  [p.name for p in self.forces + self.colliders if p.reads_time])
        stepper.run(steps)

    def stepper(self, solver, dt: float):
        """The :class:`particledyn.stepper.Stepper` that ``run(solver, dt, ...)`` uses."""
        self.run(solver, dt, 0)
        return self._steppers[(solver, float(dt))]

    def release_steppers(self) -> None:
        """Forgets the steppers of earlier ``run`` calls (and their buffers and graphs)."""
        self._steppers.clear()

    # --- the fast path's state ----------------------------------------------------------------------

    @property
    def state_array(self) -> wp.array:
        """The phase-space state itself (not a copy), shape [dim]: the array the solver interface
        reads and writes, until :meth:`adopt_state` replaces it (the stepper's first buffer)."""
        return self._y

    def adopt_state(self, y: wp.array, time: float, step_count: int, *, restored: bool = False) -> None:
        """Makes ``y`` the state (no copy), at ``time`` [s] after ``step_count`` steps: how the fast path
        hands back the buffer its last step wrote.

        Args:
            y: A phase-space array of the system's precision and device, shape [dim] (the stepper's
                buffer: the system uses it from now on).
            time: The simulated time [s].
            step_count: Steps taken.
            restored: The state is not the continuation of the current one (the last good state after
                a blow-up): caches of the current state are stale.
        """
        self.views(y)  # (checks its shape, precision and device)
        self._y = y
        self._time, self.step_count = float(time), int(step_count)
        if restored:
            self.mark_state_changed()

    @property
    def state_version(self) -> int:
        """Changes whenever the state is set from outside a solver's own update (for caches)."""
        return self._version

    # --- edits between steps ------------------------------------------------------------------

    def mark_state_changed(self) -> None:
        """Records that the state was set from outside a solver's own update (caches are stale)."""
        self._version += 1

    def mark_changed(self) -> None:
        """Tells solvers that forces or state changed between steps (e.g. an interactive mouse
        spring moved), so nothing cached from the last step (Verlet's acceleration, the stability
        bounds) is reused."""
        self._version += 1
        self._param_version += 1

    def nail(self, idx) -> None:
        """Nails particles in place (zero derivative) from now on; idx: int or index array."""
        self._set_nailed(idx, True)

    def unnail(self, idx) -> None:
        """Frees nailed particles (they need a finite positive mass)."""
        idx = validate.indices(idx, "unnail", self.particle_count)
        bad = ~(np.isfinite(self._masses[idx]) & (self._masses[idx] > 0))
        if bad.any():
            raise SceneError(f"particle {idx[np.argmax(bad)]} cannot be unnailed: it has no finite positive mass")
        self._set_nailed(idx, False)

    def _set_nailed(self, idx, value: bool) -> None:
        idx = validate.indices(idx, "nail" if value else "unnail", self.particle_count)
        self._nailed[idx] = value
        nailed = self._nailed
        m = self._masses
        self.free.assign((~nailed).astype(self.precision.np_dtype))
        self.inv_mass.assign(np.where(nailed, 0.0, 1.0 / np.where(nailed, 1.0, m)).astype(self.precision.np_dtype))
        self.mass.assign(np.where(nailed & ~np.isfinite(m), 0.0, m).astype(self.precision.np_dtype))
        self._nailed_idx = wp.array(np.flatnonzero(nailed).astype(np.int32), dtype=wp.int32, device=self.device)
        self._nail_version += 1
        if value:
            v = self.velocities()
            v[idx] = 0.0
            self._v_view().assign(v.astype(self.precision.np_dtype))
        self._version += 1

    def __repr__(self) -> str:
        return (f"ParticleSystem(particles={self.particle_count}, forces={[f.name for f in self.forces]}, "
                f"colliders={len(self.colliders)}, device={self.device}, precision={self.precision.name})")
