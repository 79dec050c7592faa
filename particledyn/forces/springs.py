"""Damped springs (Witkin's binary force), over whole spring arrays."""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import validate
from ..kernels import assembly as assembly_kernels
from ..kernels.forces import spring_walks as walks
from ..kernels.forces import springs as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force, Incidence

__all__ = ["Springs", "parameter_classes"]


def parameter_classes(*columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of the given per-spring columns, and each spring's row: (table [classes,
    len(columns)], class [springs] as int32), the table's rows in sorted order.

    A builder adds springs family by family, so equal rows come in runs: where the runs are few
    (a cloth: a handful for millions of springs), the classes are those of each run's first row,
    repeated over the run; else every row is classified (:func:`_row_classes`)."""
    count = len(columns[0])
    change = np.zeros(count, dtype=bool)
    change[:1] = True
    for col in columns:
        change[1:] |= col[1:] != col[:-1]
    starts = np.flatnonzero(change)
    if len(starts) * 8 > count:
        return _row_classes(*columns)
    table, run_class = _row_classes(*(col[starts] for col in columns))
    return table, np.repeat(run_class, np.diff(np.append(starts, count)))


def _row_classes(*columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`parameter_classes` of every row. Vectorized: each column's distinct values first, then
    the distinct combinations of their codes (np.unique on rows, axis=0, is ~10x slower)."""
    codes = np.zeros(len(columns[0]), dtype=np.int64)
    for col in columns:
        values, code = np.unique(col, return_inverse=True)
        # renumbered after each column, so the codes stay below the spring count squared
        codes = np.unique(codes * len(values) + code.reshape(-1), return_inverse=True)[1].reshape(-1)
    _, first, spring_class = np.unique(codes, return_index=True, return_inverse=True)
    table = np.stack([col[first] for col in columns], axis=1)
    return table, spring_class.reshape(-1).astype(np.int32)


class Springs(Force):
    """A set of damped springs between particle pairs.

    f_a = -[ks (|l| - r) + kd (ldot . l)/|l|] l/|l|,  f_b = -f_a,  with l = x_a - x_b.

    Args:
        ends: Particle indices, shape [spring_count, 2].
        stiffness: ks [N/m], shape [spring_count].
        damping: kd [N s/m], shape [spring_count].
        rest_length: r [m], shape [spring_count].

    Implicit solvers get the Jacobians of Baraff & Witkin, df_a/dx_a = -ks [lh lh^T + c (I - lh lh^T)]
    with c = max(1 - r/|l|, 0) (clamped under compression, which keeps the system definite) and
    df_a/dv_a = -kd lh lh^T; the damping force's x-derivative is dropped.
    """

    name = "springs"
    has_jacobian = True
    #: The fast path's spring term per device kind: "scatter" (each spring once, added to both ends:
    #: the CPU, whose launches run one thread at a time), "ell" (a per-particle gather, slot k of
    #: particle i at k n + i, one packed int32 per slot: coalesced across a warp, 4 B a slot) or
    #: "csr" (a per-particle gather over offsets, an int32 neighbour and an int32 class per slot:
    #: the reference's walk, and the fallback where one int32 cannot hold a slot). "ell" takes the
    #: rest lengths per slot where the spring set has more parameter classes than a slot holds (127:
    #: a mesh cloth, one class per distinct rest length) but few (ks, kd) pairs: the walk "ell-rest"
    #: (which a layout may also name, to force it). All of them sum each particle's springs in spring
    #: order: the reference's sums, bit for bit (kernels/forces/spring_walks.py; docs/performance.md
    #: for the measurements). :meth:`walk` says which one a system's fast path runs.
    layouts = {"cpu": "scatter", "cuda": "ell"}
    #: Whether "ell" may take the rest lengths per slot ("ell-rest"); False keeps the CSR walk for
    #: spring sets of more than 127 classes (a batch whose worlds scale the classes' ks, kd rows).
    slot_rest = True

    def __init__(self, ends, stiffness, damping, rest_length):
        self.ends, self.stiffness, self.damping, self.rest_length = validate.element_table(
            "springs", "ends", ends, 2, stiffness=stiffness, damping=damping, rest_length=rest_length)

    @property
    def spring_count(self) -> int:
        return len(self.ends)

    # --- the drawing protocol (recorder, benchmarks) ---------------------------------------------

    def segments(self) -> np.ndarray:
        """Particle index pairs to draw as lines: the springs' ends, shape [spring_count, 2]."""
        return self.ends

    def strain(self, positions: np.ndarray) -> np.ndarray:
        """Engineering strain (|x_a - x_b| - r) / r of each spring at ``positions`` [m], shape
        [particle_count, 3]; 0 for springs of zero rest length. Shape [spring_count], float64."""
        x = np.asarray(positions)
        length = np.linalg.norm(x[self.ends[:, 0]] - x[self.ends[:, 1]], axis=1)
        r = self.rest_length
        return np.divide(length - r, r, out=np.zeros(len(r)), where=r > 0)

    def validate(self, particle_count):
        validate.elements(self.ends, particle_count, "spring")
        validate.each(self.stiffness, "spring", "stiffness")
        validate.each(self.damping, "spring", "damping")
        validate.each(self.rest_length, "spring", "rest length")

    def _bind(self, system):
        p, dev = system.precision, system.device
        # Parameter classes: the distinct (ks, kd, rest) triples; a cloth has three or four.
        table, spring_class = parameter_classes(self.stiffness, self.damping, self.rest_length)
        self.class_count = len(table)
        self._ks = wp.array(table[:, 0], dtype=p.scalar, device=dev)
        self._kd = wp.array(table[:, 1], dtype=p.scalar, device=dev)
        self._rest = wp.array(table[:, 2], dtype=p.scalar, device=dev)
        self._cls = wp.array(spring_class, dtype=wp.int32, device=dev)
        self._class_of = spring_class
        self._ell = {}  # layout -> (width, slots[, slot_rest]) on the device
        self._pairs = None  # the (ks, kd) pairs' tables and each spring's pair: the ELL walk with rest per slot
        self.incidence = Incidence(self.ends, system.particle_count, dev)
        # The compact per-particle adjacency that the gather walks: for CSR slot k, the other end
        # and the spring's parameter class, in CSR (spring) order.
        order = self.incidence.order
        spring, end = order // 2, order % 2
        self._slot_other = wp.array(self.ends[spring, 1 - end], dtype=wp.int32, device=dev)
        self._slot_cls = wp.array(spring_class[spring], dtype=wp.int32, device=dev)
        self._ends = None  # per-spring end pairs: uploaded on first use (energies, the CPU scatter)
        self._params = None  # per-spring (ks, kd, rest): the CPU scatter

    def _csr(self, system) -> tuple:
        """The parameters of the per-particle (CSR) walks: the reference's, and the fast path's where
        no other layout fits: (offsets, other, cls) and the class tables (ks, kd, rest)."""
        ints = wp.array(dtype=wp.int32)
        return (Param("offsets", ints, self.incidence.offsets), Param("other", ints, self._slot_other),
                Param("cls", ints, self._slot_cls), *self._table(system))

    def _table(self, system) -> tuple:
        """The class tables' parameters (ks, kd, rest)."""
        table = wp.array(dtype=system.precision.scalar)
        return Param("ks", table, self._ks), Param("kd", table, self._kd), Param("rest", table, self._rest)

    def _ends_array(self, system) -> wp.array:
        if self._ends is None:
            self._ends = wp.array(self.ends, dtype=wp.vec2i, device=system.device)
        return self._ends

    def apply(self, system, x, v, t, f_out):
        self.accumulate(system, [Term(kernels.spring_gather, self._csr(system))], [x, v, system.mass, system.scalar(t)],
                        f_out)

    def fused_terms(self, system):
        p = system.precision
        layout = self.layouts["cpu" if system.device.is_cpu else "cuda"]
        if layout == "scatter":  # one thread runs the launch: compute each spring once
            if self._params is None:
                self._params = wp.array(np.stack([self.stiffness, self.damping, self.rest_length], axis=1),
                                        dtype=p.vec3, device=system.device)
            # without a zero rest length (in the precision: what the kernel compares), the law's test of
            # r per spring is left out
            rest_zero = (self.rest_length.astype(p.np_dtype) == 0.0).any()
            ends = (Param("ends", wp.array(dtype=wp.vec2i), self._ends_array(system)),
                    Param("params", wp.array(dtype=p.vec3), self._params))
            if rest_zero:
                return [Term(walks.spring_scatter, ends, kind="scatter", count=self.spring_count)]
            # groups of springs, their forces side by side (the same sums)
            group = walks.SCATTER_GROUP
            return [Term(walks.spring_scatter_group, (Param("count", wp.int32, self.spring_count), *ends),
                         kind="scatter", count=-(-self.spring_count // group))]
        walk = self.walk(system)
        if walk == "ell":
            return [Term(walks.spring_gather_ell, self._ell_params(system))]
        if walk == "ell-rest":
            return [Term(walks.spring_gather_ell_rest, self._ell_params(system))]
        return [Term(kernels.spring_gather, self._csr(system))]

    def walk(self, system, kind: str | None = None) -> str:
        """The springs' walk in ``system``'s fast path: "scatter" (the CPU), "ell" (the packed slots,
        (ks, kd, r) by class), "ell-rest" (the packed slots, (ks, kd) by class, r per slot: more than
        127 parameter classes) or "csr" (where no ELL slot holds the scene: 2^24 particles or more,
        more than 127 (ks, kd) pairs). A layout of "ell-rest" or "csr" is taken as given. ``kind``
        ("cpu", "cuda"): the walk on that kind of device (default: the system's)."""
        layout = self.layouts[kind or ("cpu" if system.device.is_cpu else "cuda")]
        if layout in ("scatter", "csr"):
            return layout
        if system.particle_count >= 1 << 24:
            return "csr"
        if layout == "ell" and self.class_count <= 127:
            return "ell"
        if (layout == "ell-rest" or self.slot_rest) and len(self._pair_tables()[0]) <= 127:
            return "ell-rest"
        return "csr"

    def _pair_tables(self) -> tuple:
        """(pairs [P, 2] of distinct (ks, kd), each spring's pair [springs] int32): the classes of the ELL
        walk with rest lengths per slot."""
        if self._pairs is None:
            self._pairs = parameter_classes(self.stiffness, self.damping)
        return self._pairs

    def _ell_params(self, system) -> tuple:
        """The ELL walk's parameters (:meth:`walk` "ell" or "ell-rest"): width, slots and the class
        tables (ks, kd, rest), or for "ell-rest" the pairs' (ks, kd) and the slots' rest lengths."""
        walk = self.walk(system)
        ell = self._ell_slots(system, walk)
        head = (Param("width", wp.int32, ell[0]), Param("slots", wp.array(dtype=wp.int32), ell[1]))
        if walk == "ell":
            return (*head, *self._table(system))
        table = wp.array(dtype=system.precision.scalar)
        return (*head, Param("ks", table, ell[3]), Param("kd", table, ell[4]), Param("slot_rest", table, ell[2]))

    def _ell_slots(self, system, walk: str | None = None):
        """(width, slots) of the ELL layout (see kernels/forces/spring_walks.py), or None where no ELL slot
        holds the scene (:meth:`walk`); for the walk "ell-rest" (width, slots, slot_rest, ks, kd): the
        slots' rest lengths in the slots' layout (0 past a particle's last spring) and the pairs' tables."""
        walk = walk or self.walk(system)
        if walk not in ("ell", "ell-rest"):
            return None
        if walk not in self._ell:
            n, p, dev = system.particle_count, system.precision, system.device
            offsets = self.incidence.offsets.numpy()
            degree = np.diff(offsets)
            group = walks.ELL_GROUP  # (the walks load a group of slots at a time: whole groups)
            width = -(-int(degree.max()) // group) * group if n else 0
            slots = np.full((width, n), -1, dtype=np.int32)
            order = self.incidence.order
            spring, end = order // 2, order % 2
            pairs, pair_of = self._pair_tables() if walk == "ell-rest" else (None, self._class_of)
            packed = (self.ends[spring, 1 - end].astype(np.int64) | (pair_of[spring].astype(np.int64) << 24))
            owner = np.repeat(np.arange(n), degree)
            rank = np.arange(len(order)) - np.repeat(offsets[:-1], degree)
            slots[rank, owner] = packed.astype(np.int32)
            got = (width, wp.array(slots.reshape(-1), dtype=wp.int32, device=dev))
            if walk == "ell-rest":
                rest = np.zeros((width, n), dtype=p.np_dtype)
                rest[rank, owner] = self.rest_length[spring]
                got += (wp.array(rest.reshape(-1), dtype=p.scalar, device=dev),
                        wp.array(pairs[:, 0], dtype=p.scalar, device=dev),
                        wp.array(pairs[:, 1], dtype=p.scalar, device=dev))
            self._ell[walk] = got
        return self._ell[walk]

    def jacobian_terms(self, system):
        p = system.precision
        walk = self.walk(system)
        if walk in ("ell", "ell-rest"):  # the product and the diagonal walk the force term's slots
            adjacency = self._ell_params(system)
            w = "" if walk == "ell" else "_rest"
            return [Term(getattr(walks, f"spring_jacobian_product_ell{w}"), adjacency, kind="jacobian_product"),
                    Term(getattr(walks, f"spring_jacobian_diagonal_ell{w}"), adjacency, kind="jacobian_diagonal"),
                    Term(getattr(walks, f"spring_jacobian_product_diagonal_ell{w}"), adjacency,
                         kind="jacobian_product_diagonal")]
        layout = walk
        adjacency = self._csr(system)
        diagonal = Term(kernels.spring_jacobian_diagonal, adjacency, kind="jacobian_diagonal")
        if layout == "scatter":  # one thread runs the launch: compute each spring's product once
            if self._params is None:
                self._params = wp.array(np.stack([self.stiffness, self.damping, self.rest_length], axis=1),
                                        dtype=p.vec3, device=system.device)
            return [Term(walks.spring_jacobian_scatter, (Param("ends", wp.array(dtype=wp.vec2i),
                                                                 self._ends_array(system)),
                                                           Param("params", wp.array(dtype=p.vec3), self._params)),
                         kind="jacobian_scatter", count=self.spring_count), diagonal]
        return [Term(kernels.spring_jacobian_product, adjacency, kind="jacobian_product"), diagonal]

    def add_jacobian_product(self, system, x, v, p, kx, kv, out):
        self.accumulate(system, [Term(kernels.spring_jacobian_product, self._csr(system), kind="jacobian_product")],
                        [x, v, p, system.scalar(kx), system.scalar(kv)], out)

    def add_jacobian_diagonal(self, system, x, v, kx, kv, out):
        self.accumulate(system, [Term(kernels.spring_jacobian_diagonal, self._csr(system), kind="jacobian_diagonal")],
                        [x, v, system.scalar(kx), system.scalar(kv)], out)

    def jacobian_couplings(self, system):
        return self.ends

    def add_jacobian_offdiagonal(self, system, x, v, kx, kv, matrix):
        # each CSR slot's block (i, other end), found once per matrix
        got = getattr(self, "_blocks", None)
        if got is None or got[0] is not matrix:
            order = self.incidence.order
            spring, end = order // 2, order % 2
            block = matrix.block_index(self.ends[spring, end], self.ends[spring, 1 - end])
            got = self._blocks = (matrix, wp.array(block, dtype=wp.int32, device=system.device))
        typed_launch(assembly_kernels.spring_offdiagonal_rows, dim=system.particle_count,
                  inputs=[self.incidence.offsets, self._slot_other, self._slot_cls, self._ks, self._kd, self._rest,
                          got[1], x, v, system.scalar(kx), system.scalar(kv)],
                  outputs=[matrix.matrix.values], device=system.device)

    def potential_energy(self, system, x):
        e = system.scratch_scalars("spring_energy", self.spring_count)
        typed_launch(kernels.spring_energy, dim=self.spring_count,
                  inputs=[self._ends_array(system), self._cls, self._ks, self._rest, x], outputs=[e], device=system.device)
        return system.sum(e)

    def dissipates(self, system):
        """["spring damping"] where any spring has damping kd > 0."""
        return ["spring damping"] if np.any(self.damping > 0.0) else []

    def damping_bound(self, system):
        # Gershgorin, as for the stiffness: the damping matrix's row sums, 2 sum_j kd_ij per row
        n = system.particle_count
        return 2.0 * (np.bincount(self.ends[:, 0], weights=self.damping, minlength=n)
                      + np.bincount(self.ends[:, 1], weights=self.damping, minlength=n))

    def stiffness_damping_ratio(self, system):
        elastic = self.stiffness > 0.0
        return float(np.min(self.damping[elastic] / self.stiffness[elastic])) if elastic.any() else None

    def stiffness_bound(self, system):
        n = system.particle_count
        return (np.bincount(self.ends[:, 0], weights=self.stiffness, minlength=n)
                + np.bincount(self.ends[:, 1], weights=self.stiffness, minlength=n))
