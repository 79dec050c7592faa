"""Self-contact: particle-particle repulsion within a thickness (opt-in: ``Builder.self_contact``).

Two particles closer than the thickness h that are not joined by the spring graph (within
``rings`` hops of it) repel with a penalty force, found through a ``wp.HashGrid`` and gathered per
particle (no atomics; the pair forces summed in fixed point, so the sum is independent of the
grid's visiting order: see kernels/forces/contact.py).

The fast path keeps a neighbour list (a Verlet list): at each build, every particle's partners within
h + margin (excluded pairs left out, at most ``capacity``) found through cells of width h + margin in a
table of 2^b entries (a row of cells consecutive in x consecutive in it, the rows hashed over it; the
particles sorted by cell by counting: integer atomics for their places within a cell, Warp's scan for the
cells' starts, plain kernels, so a build can sit in a conditional node of a captured CUDA graph; each particle
reads its 3 x 3 rows of cells, trimmed to the ball of one width, for the candidates after it in cell order, and
puts each pair it finds in both lists: integer slot counters, so on a GPU a cell's order and a list's may vary
between runs, not a list's content);
each evaluation walks only the list. Every pair within h
is in it while no two particles' displacements since the build differ by more than the margin (two
particles farther than h + margin apart cannot then come within h). A build lists the partners at led
positions y = x + s (v - c) (c the velocities' box's center, s = LEAD margin / its diagonal: y_i - y_j
differs from x_i - x_j by at most LEAD margin, so the lists hold at the build), which particles keeping
their velocities pass through at time s: the displacements' spread shrinks to 0 there and grows again, so
the lists hold about twice as long as lists built from x. Before each evaluation one pass over the
particles folds the displacements since the build: the lists hold if all are within margin / 2 of 0 (the
Verlet-list "skin" test), of their box's center (its diagonal at most the margin) or of that center
extrapolated from the last two evaluations'; only if none holds, a second pass checks the ball about the
box's center; only if that is wider too, it rebuilds. For particles whose velocities spread over v (their
box's diagonal) at step dt that is a rebuild every k ~ (1 + LEAD) margin / (v dt) steps of steady motion (fewer where
the velocities change within it); nothing is missed however fast they move (faster or changing motion
only rebuilds more often, at most once an evaluation). A particle with more than ``capacity``
partners walks the 27 cells around it (less the shift: the point its drift test held about) instead (slower, same forces). The reference path (``apply``) finds the pairs through a ``wp.HashGrid`` built at every
evaluation: an independent search, with the same bits (the pair forces are summed in fixed point).
"""

from __future__ import annotations

import ctypes
import math
import weakref

import numpy as np
import warp as wp

from .. import validate
from ..errors import SceneError
from ..sorting import unique
from ..kernels.forces import contact as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force

_INT32_MAX = 2**31 - 1

__all__ = ["SelfContact", "exclusion_lists", "hashed_exclusions"]

#: Cells per particle at most of the reference path's hash grid (8 bytes a cell), and at least; the fast path's
#: table has the power of two at least this many entries (4 bytes each).
_CELLS_PER_PARTICLE = 4
_MIN_CELLS = 4096
#: cells from the origin the int32 cell coordinates hold, with room to move (see SelfContact._check_cells)
_CELL_COORDINATE_MAX = 2**30


def _table_size(n: int) -> int:
    """The fast path's cell table: the power of two at least _CELLS_PER_PARTICLE * n (and _MIN_CELLS)."""
    return 1 << (max(_CELLS_PER_PARTICLE * int(n), _MIN_CELLS) - 1).bit_length()


def _descriptor_size(scalar) -> int:
    """Bytes of Warp's device-side hash grid descriptor (``HashGrid_t<T>`` in native/hashgrid.h: five
    pointers, seven ints, the context pointer, then cell width and its inverse of the scalar type)."""
    width = ctypes.c_double if scalar == wp.float64 else ctypes.c_float

    class Descriptor(ctypes.Structure):
        _fields_ = [("pointers", ctypes.c_void_p * 5), ("ints", ctypes.c_int * 7), ("context", ctypes.c_void_p),
                    ("widths", width * 2)]

    return ctypes.sizeof(Descriptor)


#: The most excluded (particle, partner) entries the lists may hold (int32 each on the device, int64 keys while
#: built): beyond, ``exclusion_lists`` refuses, naming the rings, before the memory is taken.
MAX_EXCLUDED = 2**24
#: Below this many possible pairs (n^2) the walk marks the pairs reached in a flat table of bools (n^2 bytes);
#: above, it keeps the pairs sorted and merges each ring's into them.
_DENSE_PAIRS = 2**27
#: Candidate pairs one pass of a ring's walk makes at most (the frontier split into pieces beyond).
_CHUNK = 2**22


def exclusion_lists(pairs: np.ndarray, particle_count: int, rings: int,
                    what: str = "self_contact") -> tuple[np.ndarray, np.ndarray]:
    """The particles within ``rings`` hops of each particle in the graph of ``pairs``, as CSR.

    Args:
        pairs: Joined particle pairs (springs' ends), shape [m, 2] of ints.
        particle_count: n.
        rings: Hops (>= 1: directly joined particles; 2: their neighbours too ...).
        what: The name a refusal starts with.

    Returns:
        (offsets int32 [n + 1], excluded int32 [offsets[-1]]): particle i's excluded particles are
        ``excluded[offsets[i]:offsets[i+1]]``, sorted ascending, never i itself.

    Raises:
        SceneError: the lists would hold more than ``MAX_EXCLUDED`` entries (each particle's partners within
            ``rings`` hops: a whole connected cloth once the rings span it).
    """
    n = int(particle_count)
    rings = int(rings)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    keep = a != b
    edges = unique(a[keep] * n + b[keep])
    adj_dst = edges % n
    adj_off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(edges // n, minlength=n), out=adj_off[1:])
    dense = n * n <= _DENSE_PAIRS
    if dense:  # (the pairs reached, marked: a lookup per candidate, no merge)
        seen = np.zeros(n * n, dtype=bool)
        seen[edges] = True
    reach, frontier, count = edges, edges, len(edges)

    def refuse(hops: int, at_least: int):
        raise SceneError(f"{what}: rings={rings} excludes at least {at_least} (particle, partner) pairs (each "
                         f"particle's partners within {hops} spring hops), more than the {MAX_EXCLUDED} the lists "
                         f"hold ({n} particles): give fewer rings (a few cover the partners that the springs keep "
                         f"within the thickness; each more ring lengthens every list)")

    if count > MAX_EXCLUDED:
        refuse(1, count)
    for hop in range(2, rings + 1):
        src, mid = frontier // n, frontier % n
        degree = adj_off[mid + 1] - adj_off[mid]
        if int(degree.sum()) == 0:
            break
        ends = np.cumsum(degree)
        cuts = np.searchsorted(ends, np.arange(_CHUNK, int(ends[-1]), _CHUNK), side="right")
        found, pending = [], 0
        for lo, hi in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(frontier)]])):
            d = degree[lo:hi]
            total = int(d.sum())
            if total == 0:
                continue
            start = np.repeat(adj_off[mid[lo:hi]], d)
            rank = np.arange(total) - np.repeat(np.cumsum(d) - d, d)
            new_src, new_dst = np.repeat(src[lo:hi], d), adj_dst[start + rank]
            keys = new_src * n + new_dst
            keys = keys[new_src != new_dst]
            if dense:
                keys = unique(keys[~seen[keys]])
                seen[keys] = True
            else:
                keys = unique(keys)
                at = np.minimum(np.searchsorted(reach, keys), len(reach) - 1)
                keys = keys[reach[at] != keys]  # (pieces may share keys: counted once below)
            found.append(keys)
            pending += len(keys)
            if count + pending > MAX_EXCLUDED and not dense:  # (the pieces' keys counted once)
                found = [unique(np.concatenate(found))]
                pending = len(found[0])
            if count + pending > MAX_EXCLUDED:
                refuse(hop, count + pending)
        frontier = unique(np.concatenate(found)) if len(found) > 1 else found[0] if found else edges[:0]
        count += len(frontier)
        if count > MAX_EXCLUDED:
            refuse(hop, count)
        if not dense:
            reach = np.sort(np.concatenate([reach, frontier]), kind="stable")  # (two sorted runs: a merge)
        if len(frontier) == 0:
            break
    if dense:
        reach = np.flatnonzero(seen)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(reach // n, minlength=n), out=offsets[1:])
    return offsets.astype(np.int32), (reach % n).astype(np.int32)


#: The longest exclusion list that the build's test hashes (longer ones, or one no multiplier spreads: bisection).
_HASHED_MAX = 24
#: The multipliers tried per particle (odd, fixed: the same tables every run), the first that spreads its list wins.
_MULTIPLIERS = (np.random.default_rng(20261224).integers(0, 2**31, 32, dtype=np.uint64) * 2 + 1).astype(np.uint32)


def hashed_exclusions(offsets: np.ndarray, excluded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each particle's exclusion list hashed for the build's test (kernels.excluded_hashed): slot(j) = the top 6 bits
    of the 32-bit product j * a_i, a_i the first of ``_MULTIPLIERS`` that gives the particle's ids distinct slots.

    Args:
        offsets, excluded: ``exclusion_lists``' CSR lists (int [n + 1], int [m], each list sorted).

    Returns:
        (heads int32 [n, 4], hashed int32 [m]): heads[i] = (a_i's bits, the 64-bit mask of i's slots (low, high
        word), offsets[i]); hashed = each list reordered by slot, so j's place is offsets[i] + the mask's bits below
        slot(j). a_i = 0 where the list is longer than ``_HASHED_MAX`` or no multiplier spreads it: the test then
        bisects the sorted list.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    excluded = np.asarray(excluded, dtype=np.int64)[:int(offsets[-1])]
    n, counts = offsets.size - 1, np.diff(offsets)
    owner = np.repeat(np.arange(n), counts)
    ids = excluded.astype(np.uint32)  # (32-bit products: the kernel's)
    mult = np.zeros(n, dtype=np.uint32)
    mask = np.zeros(n, dtype=np.uint64)
    one = np.uint64(1)
    todo = np.flatnonzero((counts > 0) & (counts <= _HASHED_MAX))
    for a in _MULTIPLIERS:
        if todo.size == 0:
            break
        if todo.size == n:  # (every list: its entries as they lie)
            first, entries = offsets[:-1], slice(None)
        else:  # (the unspread lists' entries, list by list)
            first = np.cumsum(counts[todo]) - counts[todo]
            entries = np.repeat(offsets[todo] - first, counts[todo]) + np.arange(int(counts[todo].sum()))
        bits = one << ((ids[entries] * a) >> np.uint32(26)).astype(np.uint64)
        spread = np.bitwise_or.reduceat(bits, first)
        won = np.bitwise_count(spread) == counts[todo]  # (distinct slots: as many bits as ids)
        mult[todo[won]], mask[todo[won]] = a, spread[won]
        todo = todo[~won]
    bit = one << ((ids * mult[owner]) >> np.uint32(26)).astype(np.uint64)
    rank = np.bitwise_count(mask[owner] & (bit - one)).astype(np.int64)  # (a spread list's place by slot)
    place = np.where(mult[owner] != 0, offsets[owner] + rank, np.arange(owner.size))
    hashed = np.empty(owner.size, dtype=np.int32)
    hashed[place] = excluded
    heads = np.stack([mult.astype(np.uint64), mask & np.uint64(0xFFFFFFFF), mask >> np.uint64(32),
                      offsets[:-1].astype(np.uint64)], axis=1)
    return heads.astype(np.uint32).view(np.int32).reshape(n, 4), hashed


class SelfContact(Force):
    """Particle-particle repulsion within a thickness (see the module docstring).

    f_i = sum_j [k (h - d_ij) - c (v_ij . n_ij)] n_ij over particles j with d_ij = |x_i - x_j| < h,
    n_ij = (x_i - x_j) / d_ij, that are not within ``rings`` hops of i in the spring graph.
    Conservative for c = 0 (potential 1/2 k (h - d)^2 per pair); pairwise antisymmetric (momentum
    is conserved exactly). Implicit solvers treat it explicitly (no Jacobian).

    Args:
        thickness: h [m] > 0.
        stiffness: k [N/m] > 0.
        damping: c [N s/m] >= 0, on the pair's normal relative velocity while in contact.
        rings: Spring-graph hops excluded (>= 1).
        margin: The neighbour list's slack [m] > 0 (partners within h + margin; rebuilt when two
            particles' displacements since the build may differ by more); None: h.
        capacity: Partners a particle's list holds (more: that particle walks the grid's cells).
    """

    name = "self-contact"
    #: pd.Batch refuses it: its grid would need a rebuild per world (Warp's grouped hash grids, world ids
    #: as groups, are the way there).
    batchable = False

    def __init__(self, thickness: float, *, stiffness: float = 1000.0, damping: float = 0.0, rings: int = 1,
                 margin: float | None = None, capacity: int = 24):
        self.thickness = validate.positive(thickness, "self_contact: thickness")
        self.stiffness = validate.positive(stiffness, "self_contact: stiffness")
        self.damping = validate.non_negative(damping, "self_contact: damping")
        self.rings = validate.count(rings, "self_contact: rings", minimum=1)
        self.margin = self.thickness if margin is None else validate.positive(margin, "self_contact: margin")
        self.capacity = validate.count(capacity, "self_contact: capacity", minimum=1)

    # --- binding -----------------------------------------------------------------------------

    def _bind(self, system):
        p, dev, n = system.precision, system.device, system.particle_count
        self._check_cells(system)
        if n * self.capacity > _INT32_MAX:  # the lists are indexed by int32 (before allocating them)
            raise SceneError(
                f"self_contact: capacity {self.capacity} x {n} particles = {n * self.capacity:,} partner slots, "
                f"beyond the {_INT32_MAX:,} the lists index: give capacity <= {_INT32_MAX // n}")
        validate.memory(f"self_contact: capacity {self.capacity}", n, particle_bytes=4 * self.capacity)
        h, margin = self.thickness, self.margin
        self.cell = h + margin
        self._scalars = tuple(p.scalar(value) for value in (h, self.cell, self.stiffness, self.damping))
        quantum = self.stiffness * h / kernels.QUANTA  # newtons per fixed-point quantum
        self._fixed = (wp.float64(1.0 / quantum), wp.float64(quantum))
        self.grid = wp.HashGrid(*self._grid_dims(system), device=dev, dtype=p.scalar)  # the reference path's search
        # The fast path's grid and lists: cells of width h + margin in a table of 2^b entries (a cell row
        # consecutive in x stays consecutive; the rows are hashed over it), the particles sorted by cell.
        cells = _table_size(n)
        self._mask = cells - 1
        # a counting sort: each particle's cell and place among its cell's (bin_points), the cells' counts, their
        # exclusive scan (the dense starts: cell c's particles from start_c), then ids, keys and positions placed
        self._cell_of = wp.empty(n, dtype=wp.int32, device=dev)
        self._rank = wp.empty(n, dtype=wp.int32, device=dev)
        self._cell_count = wp.zeros(cells + 1, dtype=wp.int32, device=dev)  # (0 between builds: scatter_sorted)
        self._cell_start = wp.zeros(cells + 1, dtype=wp.int32, device=dev)
        self._scan_storage = wp.empty(max(wp.utils.array_scan_temp_storage_size(cells + 1, wp.int32, dev), 1),
                                      dtype=wp.uint8, device=dev)  # (the scan's, kept: a captured graph refers to it)
        self._keys = wp.empty(n, dtype=wp.int32, device=dev)  # in cell order
        self._ids = wp.empty(n, dtype=wp.int32, device=dev)
        self._partners = wp.zeros(n * self.capacity, dtype=wp.int32, device=dev)
        self._partner_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self._inv_width = p.scalar(1.0 / self.cell)  # the width itself is _scalars[1]
        self._x_ref = wp.zeros(n, dtype=p.vec3, device=dev)  # the build's positions (x led by the lead time)
        # x_ref in cell order, padded to 4 components (w = 0): a candidate's position one aligned load
        self._x_sorted = wp.zeros(n, dtype=wp.types.vector(4, p.scalar), device=dev)
        self._flag = wp.zeros(1, dtype=wp.int32, device=dev)  # 1: rebuild before the next evaluation
        self._limit2 = p.scalar((0.5 * margin) ** 2)
        self._margin2 = p.scalar(0.999 * margin * margin)  # (a little under: the box's center is rounded)
        self._ball2 = p.scalar(0.25 * 0.999 * margin * margin)  # (margin / 2)^2, a little under
        # the displacement since the build that the lists allow for (0, or a center of the displacements)
        self._shift = wp.zeros(1, dtype=p.vec3, device=dev)
        self._centers = wp.zeros(2, dtype=p.vec3, device=dev)  # the displacements' box's centers, last two evaluations
        self._lead = wp.zeros(1, dtype=p.scalar, device=dev)  # the last build's lead time [s]
        self._lead_velocity = wp.zeros(1, dtype=p.vec3, device=dev)  # and the center it led from [m/s]
        # the range passes' outputs: a value a block (RANGE_BLOCK threads on CUDA, one on the CPU, each folding
        # RANGE_FAN elements), then the one value one block folds from those (the first launch's alone where it
        # is one block)
        self._range_block = 1 if dev.is_cpu else kernels.RANGE_BLOCK
        blocks = -(-n // (self._range_block * kernels.RANGE_FAN))
        sizes = [blocks, 1] if blocks > 1 else [1]
        self._ranges = [(wp.empty(m, dtype=p.vec3, device=dev), wp.empty(m, dtype=p.vec3, device=dev)) for m in sizes]
        # max |D|^2 and max |D - c'|^2 (c' the extrapolated center), folded
        self._radii = [(wp.empty(m, dtype=p.scalar, device=dev), wp.empty(m, dtype=p.scalar, device=dev)) for m in sizes]
        self._spreads = [wp.empty(m, dtype=p.scalar, device=dev) for m in sizes]  # max |D - c|^2, folded
        self._exclusions = None  # (model version, offsets, excluded, their host arrays) made on first use
        self._hashed = None  # (model version, heads, hashed): the build's hashed exclusion lists
        self._prepared = {}
        self._conditional = dev.is_cpu or wp.is_conditional_graph_supported()
        self._builds = wp.zeros(1, dtype=wp.int32, device=dev)  # the lists' builds, counted on the device
        self._energy_grid = None  # the energy's own grid (a recorder's thread may ask while steps run)
        self._descriptor = None
        if dev.is_cuda:
            # A HashGrid build captured in a CUDA graph ends by copying the grid's descriptor from one static
            # host variable per scalar type, read at replay: whatever grid was built last on the host (another
            # scene's, the energy's) by then. A captured reference evaluation copies this grid's own
            # descriptor back after it (the build leaves it unchanged: same points, cell width and buffers).
            self.grid.build(wp.array(system.positions(), dtype=p.vec3, device=dev), self.cell)
            size = _descriptor_size(p.scalar)
            self._descriptor_view = wp.array(ptr=int(self.grid.id), dtype=wp.uint8, shape=(size,), device=dev)
            self._descriptor = wp.empty(size, dtype=wp.uint8, device=dev)
            wp.copy(self._descriptor, self._descriptor_view)
        self._flag.fill_(1)  # no lists yet: the first evaluation builds them

    def _check_cells(self, system) -> None:
        """Refuses cells so small against the scene's reach that the kernels' int32 cell coordinates,
        floor(x / (h + margin)), overflow (before allocating): at most 2^30 cells from the origin, a
        factor 2 left for the particles to move."""
        x = system.positions().astype(np.float64)
        reach = float(np.abs(x).max()) if x.size else 0.0
        cell = self.thickness + self.margin
        if reach / cell >= _CELL_COORDINATE_MAX:
            extent = float((x.max(axis=0) - x.min(axis=0)).max())
            raise SceneError(
                f"self_contact: thickness {self.thickness:g} m + margin {self.margin:g} m = cells of {cell:g} m, "
                f"but the scene (extent {extent:g} m) reaches {reach:g} m from the origin: {reach / cell:.3g} cells, "
                f"beyond the {_CELL_COORDINATE_MAX:,} its int32 cell coordinates hold (give thickness + margin >= "
                f"{reach / _CELL_COORDINATE_MAX:.3g} m, or move the scene nearer the origin)")
        fin = np.finfo(system.precision.np_dtype)
        if 1.0 / cell > float(fin.max) or self.thickness < float(fin.tiny):  # (the kernels' h and 1 / cell)
            raise SceneError(f"self_contact: thickness {self.thickness:g} m + margin {self.margin:g} m = cells of "
                             f"{cell:g} m, beyond {system.precision.name}'s range (h below its smallest normal "
                             f"number or 1 / (h + margin) beyond its largest): use other units")

    def _grid_dims(self, system) -> tuple[int, int, int]:
        """Cells per axis from the scene's extent at build, at most ~4 cells a particle (hashing wraps
        beyond: correct anywhere, fastest where the scene started)."""
        x = system.positions().astype(np.float64)
        extent = np.ceil((x.max(axis=0) - x.min(axis=0)) / self.cell).astype(np.int64) + 3
        budget = max(_CELLS_PER_PARTICLE * system.particle_count, _MIN_CELLS)
        dims = np.maximum(extent, 1)
        while int(np.prod(dims)) > budget:
            dims = np.maximum(dims * 3 // 4, 1)
        return tuple(int(d) for d in dims)

    def exclusions(self, system) -> tuple[wp.array, wp.array]:
        """(offsets, excluded) on the device: CSR lists of each particle's excluded partners, made from
        the system's springs and angle springs (their pairs joined) once per model version."""
        got = self._exclusions
        if got is None or got[0] != system.model_version:
            pairs = [np.zeros((0, 2), dtype=np.int64)]
            for force in system.forces:
                ends = getattr(force, "ends", None)
                elements = getattr(force, "elems", None)
                if ends is not None:
                    pairs.append(np.asarray(ends).reshape(-1, 2))
                elif elements is not None:  # an n-ary element joins all its particles
                    e = np.asarray(elements)
                    pairs += [e[:, [a, b]] for a in range(e.shape[1]) for b in range(a + 1, e.shape[1])]
            offsets, excl = exclusion_lists(np.concatenate(pairs), system.particle_count, self.rings)
            dev = system.device
            got = self._exclusions = (system.model_version, wp.array(offsets, dtype=wp.int32, device=dev),
                                      wp.array(np.append(excl, -1).astype(np.int32), dtype=wp.int32, device=dev),
                                      (offsets, excl))
        return got[1], got[2]

    def hashed_exclusions(self, system) -> tuple[wp.array, wp.array]:
        """(heads vec4i [n], hashed int32) on the device: ``hashed_exclusions`` of ``exclusions``, once per model
        version (the build's exclusion test)."""
        got = self._hashed
        if got is None or got[0] != system.model_version:
            self.exclusions(system)
            heads, hashed = hashed_exclusions(*self._exclusions[3])  # (the host's lists: no copy back)
            dev = system.device
            got = self._hashed = (system.model_version, wp.array(heads, dtype=wp.vec4i, device=dev),
                                  wp.array(np.append(hashed, -1).astype(np.int32), dtype=wp.int32, device=dev))
        return got[1], got[2]

    # --- the grid ------------------------------------------------------------------------------

    def rebuild(self, system, x: wp.array, v: wp.array | None = None, mark=None) -> None:
        """Builds the fast path's grid and neighbour lists for positions ``x`` [m] and velocities ``v``
        [m/s] (vec3 [particle_count]; None: still) and remembers them: built from y = x + s (v - c), c the
        velocities' box's center and s = LEAD margin / (its diagonal) the lead time (kernels.lead_decision: the
        lists hold at x, and about twice as long as lists built from x while the particles keep their
        velocities). ``mark(phase)``, if given, is called after each phase ("sort": the lead, the particles
        binned and counted by cell; "cells": each cell's range (the counts' scan) and the particles, their keys and
        positions placed in cell order; "partners": the lists and the build's counters): a benchmark's timer."""
        dev, n = system.device, system.particle_count
        inv_width, width = self._inv_width, self._scalars[1]
        offsets, excl = self.exclusions(system)
        mark = mark or (lambda phase: None)
        if v is None:
            self._lead.zero_()
            self._lead_velocity.zero_()
            v = x
        else:
            margin = [system.precision.scalar(self.margin)]
            self._fold(system, kernels.velocity_range, [v], self._ranges, kernels.fold_range, margin, margin,
                       [self._lead, self._lead_velocity])
        typed_launch(kernels.bin_points, dim=n, inputs=[inv_width, self._mask, self._lead, self._lead_velocity, x, v],
                     outputs=[self._cell_of, self._rank, self._cell_count, self._x_ref, self._partner_count], device=dev)
        mark("sort")
        wp.utils.array_scan(self._cell_count, self._cell_start, inclusive=False, temp_storage=self._scan_storage)
        # the ids, keys and positions in cell order: a cell's candidates read side by side, not through the ids
        typed_launch(kernels.scatter_sorted, dim=n, inputs=[self._cell_of, self._rank, self._cell_start, self._x_ref],
                     outputs=[self._ids, self._keys, self._x_sorted, self._cell_count], device=dev)
        mark("cells")
        heads, hashed = self.hashed_exclusions(system)
        typed_launch(kernels.gather_partners, dim=n,
                     inputs=[width, inv_width, self._mask, self.capacity, offsets, excl, heads, hashed, self._cell_start,
                             self._ids, self._x_sorted, self._keys],
                     outputs=[self._partners, self._partner_count, self._flag, self._shift, self._centers, self._builds],
                     device=dev)
        mark("partners")

    def _fold(self, system, first, inputs, levels, fold, first_params, fold_params, decided):
        """Runs ``first`` (a tiled launch, RANGE_FAN elements a thread; ``first_params`` after its element and
        thread counts) into ``levels[0]`` (a tuple of arrays, a value a block), then, where that is more than one
        block, ``fold`` (one block; ``fold_params`` after the blocks' count) into ``levels[1]``: the launch that
        ends with one value writes its decision to ``decided`` (its outputs after the level's)."""
        dev, n, block = system.device, system.particle_count, self._range_block
        blocks = levels[0][0].shape[0]
        typed_launch(first, blocks, inputs=[n, blocks * block, *first_params, *inputs], outputs=[*levels[0], *decided],
                     block_dim=block, device=dev)
        if len(levels) > 1:
            typed_launch(fold, 1, inputs=[blocks, *fold_params, *levels[0]], outputs=[*levels[1], *decided],
                         block_dim=block, device=dev)

    def drift(self, system, x: wp.array) -> None:
        """Sets the rebuild flag unless the lists still hold at ``x``: every displacement since the build within
        margin / 2 of 0 (the Verlet-list skin test), of the displacements' box's center (its diagonal at most the
        margin: a falling or sliding cloth) or of that center extrapolated from the last two evaluations' (a
        spread that moves on). One pass over the particles folds all three (min, max: exact, in any order),
        RANGE_FAN elements a thread, a block's values by tile reductions; one block folds the blocks' and decides
        (kernels.drift_decision): two launches."""
        levels = [(lo, hi, r0, rc) for (lo, hi), (r0, rc) in zip(self._ranges, self._radii)]
        bounds = [self._limit2, self._margin2, self._ball2]
        self._fold(system, kernels.drift_range, [x, self._x_ref], levels, kernels.fold_drift, [self._centers, *bounds],
                   bounds, [self._flag, self._shift, self._centers])

    def settle_ball(self, system, x: wp.array) -> None:
        """Clears the rebuild flag where every displacement is within margin / 2 of the box's center (``drift``
        ran first: its box), though the box's diagonal is over the margin: no two displacements then differ by
        more than the margin either. Folds max |D_i - c|^2 on the device (exact, in any order)."""
        lo, hi = self._ranges[-1]
        box = [lo, hi, self._ball2]
        self._fold(system, kernels.displacement_spread, [x, self._x_ref], [(r,) for r in self._spreads],
                   kernels.fold_max, box, box, [self._flag, self._shift])

    @property
    def rebuilds(self) -> int:
        """The fast path's list builds so far, in graph replays too (0 before the scene is bound)."""
        builds = getattr(self, "_builds", None)
        return 0 if builds is None else int(builds.numpy()[0])

    def overflowed(self) -> int:
        """How many particles' lists overflowed at the last build (they walk the grid's cells)."""
        return int((self._partner_count.numpy() > self.capacity).sum())

    def prepare(self, system, x: wp.array, v: wp.array) -> list:
        """The launches that keep the lists valid for an evaluation at ``x``, ``v`` (callables, recordable
        into a captured graph): the drift test (``drift``); if it fails, the displacements' ball about their
        box's center (``settle_ball``); a rebuild if that is wider than the margin too. The fast path runs
        them before each evaluation."""
        key = (x.ptr, v.ptr, system.model_version)
        got = self._prepared.get(key)
        if got is None:
            dev = system.device

            def run():
                # A device without conditional graph nodes rebuilds whenever it captures (the forces are
                # the same either way: every pair within h is in any valid list, summed in fixed point).
                if not self._conditional and dev.is_capturing:
                    self.rebuild(system, x, v)
                    return
                self.drift(system, x)

                def unsettled():  # (nested: where the drift test holds, as at most steps, one conditional node)
                    self.settle_ball(system, x)
                    wp.capture_if(self._flag, on_true=lambda: self.rebuild(system, x, v))

                try:
                    wp.capture_if(self._flag, on_true=unsettled)
                except RuntimeError:  # a driver that refuses the build's sort in a conditional body
                    if not dev.is_capturing:
                        raise
                    self._conditional = False
                    self.rebuild(system, x, v)

            if len(self._prepared) > 16:
                self._prepared.clear()
            got = self._prepared[key] = [run]
        return got

    # --- the force -----------------------------------------------------------------------------

    def _params(self, system) -> list:
        offsets, excl = self.exclusions(system)
        return [wp.uint64(self.grid.id), *self._scalars, *self._fixed, offsets, excl]

    def apply(self, system, x, v, t, f_out):
        self.grid.build(x, self.cell)
        if self._descriptor is not None and system.device.is_capturing:
            wp.copy(self._descriptor_view, self._descriptor)
        typed_launch(kernels.self_contact_forces, dim=system.particle_count,
                  inputs=[*self._params(system), x, v, system.scalar(t)], outputs=[f_out], device=system.device)

    def fused_terms(self, system):
        p = system.precision
        ints = wp.array(dtype=wp.int32)
        offsets, excl = self.exclusions(system)
        h, _, k, c = self._scalars
        values = [h, self._inv_width, k, c, *self._fixed, offsets, excl, self._mask, self._cell_start, self._ids,
                  self._x_sorted, self._partners, self._partner_count, self.capacity, self._shift]
        names = [("thickness", p.scalar), ("inv_width", p.scalar), ("stiffness", p.scalar), ("damping", p.scalar),
                 ("to_fixed", wp.float64), ("from_fixed", wp.float64), ("excl_offsets", ints), ("excl", ints),
                 ("mask", wp.int32), ("cell_start", ints), ("sorted_ids", ints),
                 ("x_sorted", wp.array(dtype=wp.types.vector(4, p.scalar))), ("partners", ints), ("partner_count", ints),
                 ("capacity", wp.int32), ("shift", wp.array(dtype=p.vec3))]
        return [Term(kernels.self_contact_list_term, tuple(Param(k, d, val) for (k, d), val in zip(names, values)))]

    def potential_energy(self, system, x):
        if self._energy_grid is None:
            self._energy_grid = wp.HashGrid(*self._grid_dims(system), device=system.device, dtype=system.precision.scalar)
        self._energy_grid.build(x, self.cell)
        e = system.scratch_scalars("self_contact_energy", system.particle_count)
        offsets, excl = self.exclusions(system)
        h, radius, k, _ = self._scalars
        typed_launch(kernels.self_contact_energy, dim=system.particle_count,
                  inputs=[wp.uint64(self._energy_grid.id), h, radius, k, offsets, excl, x], outputs=[e],
                  device=system.device)
        return system.sum(e)

    def dissipates(self, system):
        """["self-contact damping"] for a damping c > 0."""
        return ["self-contact damping"] if self.damping > 0.0 else []

    def contacts(self, system) -> np.ndarray:
        """The contacts each particle is counted for in the stability bounds, per particle: those it can
        have against a layer of the scene's spacing s (its shortest spring), 1 + pi (h / s)^2; in a scene
        without springs (no spacing), its partners within h at the system's current positions (excluded
        pairs aside), at least 1 (it was 1: a packed cloud of particles, each in contact with 18 others, ran
        at 0.9 times that limit with its energy doubled). The system keeps the bounds it takes until its
        parameters or nails change (the pre-flight check's: those of the initial state)."""
        n = system.particle_count
        rest = [np.asarray(f.rest_length) for f in system.forces if getattr(f, "rest_length", None) is not None]
        rest = np.concatenate(rest) if rest else np.zeros(0)
        rest = rest[rest > 0]
        if rest.size:
            return np.full(n, 1.0 + math.pi * (self.thickness / float(rest.min())) ** 2)
        from scipy.spatial import cKDTree

        x = system.positions().astype(np.float64)
        got = getattr(self, "_contacts_at", None)  # (the stiffness and damping bounds ask at the same positions)
        if got is not None and got[0]() is system and got[1] == self.thickness and np.array_equal(got[2], x):
            return got[3]
        pairs = cKDTree(x).query_pairs(self.thickness, output_type="ndarray").astype(np.int64)
        self.exclusions(system)
        offsets, excl = self._exclusions[3]
        if len(excl) and len(pairs):  # (the pairs the springs' graph joins do not touch)
            owner = np.repeat(np.arange(n, dtype=np.int64), np.diff(np.asarray(offsets, dtype=np.int64)))
            joined = np.isin(pairs[:, 0] * n + pairs[:, 1], owner * n + np.asarray(excl, dtype=np.int64))
            pairs = pairs[~joined]
        counts = np.maximum(np.bincount(pairs.reshape(-1), minlength=n).astype(np.float64), 1.0)
        self._contacts_at = (weakref.ref(system), self.thickness, x, counts)
        return counts

    def stiffness_bound(self, system):
        """k times :meth:`contacts`, per particle."""
        return self.stiffness * self.contacts(system)

    def damping_bound(self, system):
        return 2.0 * self.damping * self.contacts(system) if self.damping > 0.0 else None
