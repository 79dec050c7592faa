"""The force-object protocol (Witkin: forces are heterogeneous black boxes)."""

from __future__ import annotations

import numpy as np
import warp as wp

from ..binding import Bindable
from ..fused import term_kernel
from ..kernels.forces import base as state_kernels
from ..kernels.modules import typed_launch

__all__ = ["Force", "Incidence"]


class Force(Bindable):
    """A force object: points to the particles it influences and adds in its own forces.

    A force is described by the user (host-side parameters) and bound to a system at build time;
    binding makes a copy that owns the device arrays. ``apply`` is invoked by the system's
    derivative loop in its "accumulate" phase and must only *add* to ``f_out``.
    """

    #: Short name used in logs and summaries.
    name = "force"

    def apply(self, system, x: wp.array, v: wp.array, t: float, f_out: wp.array) -> None:
        """Adds this force's forces [N] to ``f_out``, shape [particle_count] of vec3.

        By default its :meth:`particle_terms` through the kernels generated from them (see
        :meth:`accumulate`); a force without them implements this itself."""
        terms = self.particle_terms(system)
        if terms is None:
            raise NotImplementedError(f"{type(self).__name__} has neither apply nor particle_terms")
        self.accumulate(system, terms, [x, v, system.mass, system.scalar(t)], f_out)

    def particle_terms(self, system) -> list | None:
        """The force as per-particle terms (:class:`particledyn.fused.Term` of kind "particle": the
        force on particle i), or None (the default): what both paths call where a force is one, the
        reference through :meth:`apply`'s generated kernels and the fast path (the default
        :meth:`fused_terms`)."""
        return None

    def accumulate(self, system, terms, inputs: list, out: wp.array) -> None:
        """Launches the reference kernel of each term (:func:`particledyn.fused.term_kernel`: out_i +=
        term(params, i, state), one thread per particle), in order: how ``apply`` and the Jacobian
        methods of a force whose terms are per-particle run the fast path's functions.

        Args:
            system: The particle system.
            terms: The force's terms (:class:`particledyn.fused.Term`) of one kind: "particle",
                "jacobian_product" or "jacobian_diagonal".
            inputs: The kind's state inputs: (x, v, mass, t) / (x, v, p, kx, kv) / (x, v, kx, kv).
            out: The accumulator, shape [particle_count] of vec3 (mat33 for the diagonal blocks).
        """
        made = self.__dict__.setdefault("_term_kernels", {})
        for term in terms:
            key = (term.func, term.kind, system.precision.name,
                   tuple(v if isinstance(v, (int, float)) else id(v) for v in (q.value for q in term.params)))
            got = made.get(key)
            if got is None:
                if len(made) > 16:
                    made.clear()
                got = made[key] = term_kernel(term, system.precision)  # (the struct holds the values)
            wp.launch(got[0], dim=system.particle_count, inputs=[got[1], *inputs], outputs=[out],
                      device=system.device)

    def fused_terms(self, system) -> list | None:
        """The force's physics as fast-path terms (:class:`particledyn.fused.Term`), or None.

        The terms call the same ``@wp.func`` s as :meth:`apply`'s kernels, so the force law exists
        once. A force that returns None (the default, e.g. a hand-written force with only
        ``apply``) still runs on the fast path: its ``apply`` adds into an extra force array
        before each fused evaluation (and the step loop is not graph-captured). By default the
        :meth:`particle_terms`.
        """
        return self.particle_terms(system)

    def prepare(self, system, x: wp.array, v: wp.array) -> list:
        """Launches (callables, recordable into captured graphs) that the fast path runs before each
        fused evaluation at (x, v): what keeps the force's own structures valid (self-contact's hash
        grid). None for most forces: an empty list."""
        return []

    def potential_energy(self, system, x: wp.array) -> float:
        """Potential energy [J] of the conservative part of the force at positions ``x``."""
        return 0.0

    #: Whether the force's law reads the time (a user field): in float32 its kernels get the clock in
    #: float32, which must resolve a step (``validate.clock_resolution``).
    reads_time = False

    def constant_acceleration(self):
        """The acceleration [m/s^2] (a 3-vector) this force gives every free particle, where it is one
        constant for all (gravity), else None (the default): the first step's velocity change that
        ``validate.step_resolution`` adds to a particle's (a particle at rest far out under gravity)."""
        return None

    def singularity(self, x, v=None, t: float = 0.0) -> str | None:
        """What a blow-up of a particle last at ``x`` [m] (velocity ``v`` [m/s], time ``t`` [s]) owes to a
        point or axis where this force is singular (the watchdog's advice: a field with softening 0, a
        user field that is not finite there), or None (the default: nowhere singular)."""
        return None

    def dissipates(self, system) -> list[str]:
        """What this force changes the mechanical energy by, besides the integrator's error, in words
        (a run's summary names them): none for a force with a potential, "work by <name>" for one
        without (a field, a vortex); damped and dragging forces name their damping."""
        return [] if type(self).potential_energy is not Force.potential_energy else [f"work by {self.name}"]

    def stiffness_bound(self, system) -> np.ndarray | None:
        """Per-particle upper bound of the summed stiffness acting on it [N/m], or None.

        The system turns these into the Gershgorin bound omega_max^2 <= max_i 2 S_i / m_i.
        """
        return None

    def damping_bound(self, system) -> np.ndarray | None:
        """Per-particle upper bound of the summed damping acting on it [N s/m], or None.

        The system turns these into c_max = max_i D_i / m_i, the fastest velocity decay rate,
        which limits explicit steps too (h c < 2 for Euler).
        """
        return None

    def viscous_damping(self, system) -> np.ndarray | None:
        """Per-particle coefficient c_i [N s/m] of a viscous force -c_i v_i that this force applies
        (drag, wind), or None. The system's damping floor (the least damping of every mode, which
        explicit Euler and midpoint need to be stable at all) comes from these."""
        return None

    def stiffness_damping_ratio(self, system) -> float | None:
        """The smallest kd / ks [s] over this force's elastic elements (damped springs), or None if it
        has none: with it, the modal damping of a mode of frequency omega is at least r omega^2."""
        return None

    # --- Jacobians, for implicit solvers (optional) ---------------------------------------------

    #: True if the force supplies its Jacobian products below (or has a zero Jacobian, like
    #: gravity). A force with ``has_jacobian = False`` is treated explicitly by implicit solvers:
    #: its forces enter the right-hand side at the start of the step, but not the system matrix.
    has_jacobian = False

    def add_jacobian_product(self, system, x: wp.array, v: wp.array, p: wp.array, kx: float, kv: float,
                             out: wp.array) -> None:
        """Adds (kx df/dx + kv df/dv) p to ``out``, at the state (x, v).

        Args:
            x, v: Positions [m] and velocities [m/s], shape [particle_count] of vec3.
            p: The vector multiplied, shape [particle_count] of vec3.
            kx, kv: Weights of the position and velocity Jacobians (an implicit Euler step uses
                kx = -h^2, kv = -h).
            out: Accumulator, shape [particle_count] of vec3; only added to.
        """

    def add_jacobian_diagonal(self, system, x: wp.array, v: wp.array, kx: float, kv: float,
                              out: wp.array) -> None:
        """Adds the particles' 3x3 diagonal blocks of (kx df/dx + kv df/dv) to ``out``.

        ``out`` has shape [particle_count] of mat33 (for block-Jacobi preconditioners).
        """

    def jacobian_terms(self, system) -> list | None:
        """The Jacobian's fast-path terms (:class:`particledyn.fused.Term`), or None if it has none.

        Two terms, of kinds ``"jacobian_product"``, a ``@wp.func (params..., i, x, v, p, xi, vi, pi,
        kx, kv) -> vec3`` giving particle i's row of (kx df/dx + kv df/dv) p, and
        ``"jacobian_diagonal"``, ``(params..., i, x, v, xi, vi, kx, kv) -> mat33`` its 3x3 diagonal
        block; :meth:`add_jacobian_product` and :meth:`add_jacobian_diagonal` launch kernels that
        call the same functions (one copy of the Jacobian). A third term of kind
        ``"jacobian_product_diagonal"``, ``(params..., i, x, v, p, xi, vi, pi, kx, kv, dkx, dkv) ->
        (vec3, mat33)``, may follow them: both at once (the diagonal with dkx, dkv), the same bits in
        one pass over the force's elements, with the product term's parameters; the fused implicit
        step uses it where it needs both (the step's start). On the CPU, a ``"jacobian_scatter"``
        term ``(params..., e, x, v, p, kx, kv, acc)`` may take the product's place: it adds element
        e's products into ``acc`` (``count`` elements, launched in order), each element computed once
        where a per-particle gather computes it at each end. An empty list: the Jacobian is zero
        (gravity). None (the default): the fused implicit step is not available for the scene,
        which then runs on the reference path.
        """
        return None

    def jacobian_couplings(self, system) -> np.ndarray | None:
        """The pairs of particles (a, b) whose off-diagonal 3x3 blocks of the Jacobian this force
        fills, shape [k, 2] (the assembled system matrix's pattern, particledyn/assembly.py), or None
        (the default) if the force cannot say: the matrix is then not assembled (no multigrid). An
        empty array: the Jacobian is block diagonal (``add_jacobian_diagonal`` holds all of it)."""
        return None

    def add_jacobian_offdiagonal(self, system, x: wp.array, v: wp.array, kx: float, kv: float, matrix) -> None:
        """Adds this force's off-diagonal blocks of (kx df/dx + kv df/dv) to ``matrix.matrix.values``
        (a :class:`particledyn.assembly.SystemMatrix`; ``matrix.block_index(rows, cols)`` gives the
        positions), one thread per row, writing only that row (no float atomics). The diagonal
        blocks come from :meth:`add_jacobian_diagonal`. Nothing to add for a block-diagonal Jacobian."""

    def add_dfdx_product(self, system, x: wp.array, v: wp.array, dx: wp.array, out: wp.array) -> None:
        """Adds (df/dx) dx to ``out`` [N] (shapes [particle_count] of vec3)."""
        self.add_jacobian_product(system, x, v, dx, 1.0, 0.0, out)

    def add_dfdv_product(self, system, x: wp.array, v: wp.array, dv: wp.array, out: wp.array) -> None:
        """Adds (df/dv) dv to ``out`` [N] (shapes [particle_count] of vec3)."""
        self.add_jacobian_product(system, x, v, dv, 0.0, 1.0, out)


class Incidence:
    """CSR map from particles to the element slots that act on them.

    Element ``e`` of arity ``k`` writes the force on its ``s``-th particle into slot ``k e + s``;
    the gather sums, for each particle, its slots in a fixed order: no atomics, deterministic.
    """

    def __init__(self, elements: np.ndarray, particle_count: int, device):
        elements = np.asarray(elements, dtype=np.int64)
        flat = elements.reshape(-1)
        order = np.argsort(flat, kind="stable").astype(np.int32)
        counts = np.bincount(flat, minlength=particle_count)
        offsets = np.zeros(particle_count + 1, dtype=np.int32)
        np.cumsum(counts, out=offsets[1:])
        #: Slot indices in CSR order (NumPy), shape [slot_count]: slot k * arity + end.
        self.order = order
        self.slot_count = flat.size
        self.max_degree = int(counts.max()) if counts.size else 0
        self.offsets = wp.array(offsets, dtype=wp.int32, device=device)
        self._device = device
        self._slots = None

    @property
    def slots(self) -> wp.array:
        """The slot indices in CSR order on the device, uploaded on first use (forces that walk
        their own per-particle adjacency, like springs, never need them)."""
        if self._slots is None:
            self._slots = wp.array(self.order, dtype=wp.int32, device=self._device)
        return self._slots

    def gather(self, system, slot_f: wp.array, f_out: wp.array) -> None:
        """f_out[i] += sum of slot_f over the slots of particle i (vec3 or mat33 slots)."""
        typed_launch(
            state_kernels.gather_incident,
            dim=system.particle_count,
            inputs=[self.offsets, self.slots, slot_f],
            outputs=[f_out],
            device=system.device,
        )
