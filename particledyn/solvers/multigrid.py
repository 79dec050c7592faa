"""A smoothed-aggregation algebraic multigrid preconditioner for the implicit solve (kernels in
kernels/solvers/multigrid.py): a symmetric V-cycle over the assembled system matrix
(particledyn/assembly.py), for any spring network.

Set-up, once per topology (the forces' couplings and the nails), on the host, only what the device
needs: per level the standard aggregation (Vanek, Mandel and Brezina 1996, PyAMG's C++ pass) of the
scalar particle graph (level 0: the couplings between free particles; then the aggregates'
adjacency), the pattern of the tentative prolongator T_l, and the block patterns of A T, A P and
P^T A P by scipy's symbolic products; each level's rho(D^-1 A) by power iteration on the device.
The near-null space is the rigid-body modes (Tamstorf, Jones and McCormick 2015, for cloth): each
coarse node carries its aggregate's three translations and three rotations about the aggregate's
current centroid (6x6 coarse blocks), T_l refilled from the positions at each refresh;
``near_null="translations"`` keeps 3x3 blocks and PyAMG's fit_candidates of the translations, fixed.
Each :meth:`Multigrid.refresh` then recomputes on the device, level by level, the weighted
block-Jacobi inverse W_l = w_l D_l^-1, T_l, the smoothed prolongator P_l = (I - W_l A_l) T_l and the
Galerkin operator A_(l+1) = P_l^T A_l P_l (one thread per block of each product, its terms in a
fixed order, no float atomics; the launches recorded once and replayed), and the coarsest level's
inverse (host: that level has at most ``max_coarse`` nodes); with ``coarse_precision`` "products"
(the default for the rigid-body modes in float32) all of it in float64 from float64 copies, the
V-cycle's operators cast back. The implicit solver refreshes every
``refresh_every`` steps and W_0 at every step. The finest level's smoother and residual may be
matrix-free (:class:`FineLevel`, set as ``fine``).

A V-cycle (:meth:`Multigrid.apply`): weighted block Jacobi before and after the coarse correction,
the same sweeps both sides (in the reverse order after; at the finest level each sweep with its
factor of a Chebyshev smoother, :meth:`Multigrid.sweep_factors`), the coarsest level solved exactly,
the nails' filter on the result, so the preconditioner B is symmetric and positive definite on the
free subspace and CG stays CG.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp
import warp.sparse as sparse

from ..kernels.modules import made_once, one_module, typed_launch
from ..kernels.solvers.cg import pcg_kernels
from ..kernels.solvers import multigrid as kernels


__all__ = ["FINE_LEVEL", "FineLevel", "Multigrid", "auto_fine_level", "auto_near_null", "auto_coarse_precision",
           "auto_sweeps", "planned_fine_level", "planned_near_null"]


_TYPES: dict = {}


def _vector(k: int, precision):
    """The Warp vector type of k components of the precision's scalar (made once)."""
    key = ("v", k, precision.name)
    if key not in _TYPES:
        _TYPES[key] = precision.vec3 if k == 3 else wp.types.vector(k, precision.scalar)
    return _TYPES[key]


def _block(rows: int, cols: int, precision):
    """The Warp matrix type of rows x cols blocks of the precision's scalar (made once)."""
    key = ("m", rows, cols, precision.name)
    if key not in _TYPES:
        _TYPES[key] = precision.mat33 if (rows, cols) == (3, 3) else wp.types.matrix((rows, cols), precision.scalar)
    return _TYPES[key]


class _Level:
    """One level: its operator (BSR of bs x bs blocks: bs = 3 at the finest level, 6 at the coarse
    levels of the rigid-body modes), the weighted inverse diagonal W = w D^-1, the prolongator from
    the next level (and its plans), the level's vectors, and for the rigid-body modes its nodes'
    positions and spreads (an aggregate's centroid and rms radius)."""

    def __init__(self, A, n, bs, precision, device):
        self.A, self.n, self.bs, self.precision = A, n, bs, precision
        vec = _vector(bs, precision)
        self.winv = wp.zeros(n, dtype=_block(bs, bs, precision), device=device)
        self.b = wp.zeros(n, dtype=vec, device=device)
        self.x = wp.zeros(n, dtype=vec, device=device)
        self.y = wp.zeros(n, dtype=vec, device=device)
        self.r = wp.zeros(n, dtype=vec, device=device)
        self.e = wp.zeros(n, dtype=vec, device=device)
        self.P = self.galerkin = self.prolongator = None
        self.positions = self.spread = None
        self.P_cycle = self.restrict_values = None  # the V-cycle's P and P^T's blocks (mixed: a cast copy)
        self.to_coarse = self.from_coarse = None    # (mixed precision) the restriction's and prolongation's
                                                    # vectors in this level's precision
        self.omega = 1.0


def _standard_aggregation(offsets: np.ndarray, columns: np.ndarray, n: int) -> np.ndarray:
    """Each node's aggregate (-1: none) by PyAMG's standard aggregation (Vanek, Mandel and Brezina's
    greedy pass over the graph with CSR ``offsets``, ``columns``; an isolated node joins none), shape [n]."""
    from pyamg import amg_core

    aggregate = np.empty(n, dtype=np.int32)
    cpts = np.empty(n, dtype=np.int32)
    amg_core.standard_aggregation(n, np.ascontiguousarray(offsets, dtype=np.int32),
                                  np.ascontiguousarray(columns, dtype=np.int32), aggregate, cpts)
    return aggregate


def _tentative(aggregate: np.ndarray, candidates: np.ndarray, nc: int, precision):
    """The tentative prolongator T of the translations (PyAMG's fit_candidates, vectorized): the fine
    block i, the candidate b_i I, goes to its aggregate a as T_ia = b_i / sqrt(sum_(k in a) b_k^2) I;
    returns (T as a scipy BSR of 3x3 blocks, sorted, [3 n x 3 nc]; the coarse candidates
    sqrt(sum_(k in a) b_k^2), shape [nc])."""
    import scipy.sparse

    n = len(aggregate)
    inside = aggregate >= 0
    norm = np.sqrt(np.bincount(aggregate[inside], weights=candidates[inside] ** 2, minlength=nc))
    rows = np.flatnonzero(inside)
    cols = aggregate[inside].astype(np.int64)
    scale = candidates[rows] / norm[cols]
    data = scale[:, None, None] * np.eye(3)[None]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(inside, out=indptr[1:])
    T = scipy.sparse.bsr_matrix((data, cols, indptr), shape=(3 * n, 3 * nc))
    return T, norm


def _rigid_pattern(aggregate: np.ndarray, nc: int):
    """The pattern of the rigid-body modes' tentative prolongator (one block per node in an aggregate,
    in its aggregate's column) and each aggregate's members: (t_offsets, t_columns, member_offsets,
    members), int64."""
    n = len(aggregate)
    inside = aggregate >= 0
    t_offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(inside, out=t_offsets[1:])
    t_columns = aggregate[inside].astype(np.int64)
    nodes = np.flatnonzero(inside)
    members = nodes[np.argsort(t_columns, kind="stable")]
    member_offsets = np.zeros(nc + 1, dtype=np.int64)
    np.cumsum(np.bincount(t_columns, minlength=nc), out=member_offsets[1:])
    return t_offsets, t_columns, member_offsets, members


def _spd_inverse(a: np.ndarray) -> np.ndarray:
    """The inverse of a symmetric positive semidefinite matrix on the subspace it reaches (an unknown
    with an empty row: 0 in the inverse), by a Cholesky factorization of D^-1/2 A D^-1/2 (D its
    diagonal) to check it is definite, then its inverse; where that fails or is within 1e-12 of singular, the pseudo-inverse (eigenvalues below
    1e-10 of the largest dropped)."""
    import scipy.linalg

    d = np.diag(a).copy()
    empty = ~(d > 0.0)
    scale = np.where(empty, 0.0, 1.0 / np.sqrt(np.where(empty, 1.0, d)))
    m = a * scale[:, None] * scale[None, :]
    m[empty, empty] = 1.0
    try:
        factor = scipy.linalg.cho_factor(m, lower=True, check_finite=True)
        if np.min(np.abs(np.diag(factor[0]))) ** 2 < 1e-12:
            raise np.linalg.LinAlgError("nearly singular")
        inv = np.linalg.inv(m)  # (LAPACK's LU: far faster here than the triangular solves)
        inv = 0.5 * (inv + inv.T)
    except (np.linalg.LinAlgError, ValueError):
        inv = np.linalg.pinv(m, rcond=1e-10, hermitian=True)
    inv = inv * scale[:, None] * scale[None, :]
    inv[empty, :] = 0.0
    inv[:, empty] = 0.0
    return inv


def _ints(a, device) -> wp.array:
    return wp.array(np.ascontiguousarray(a).astype(np.int32), dtype=wp.int32, device=device)


def _pattern(offsets, columns, shape):
    """The scipy CSR pattern (ones) of a block pattern."""
    import scipy.sparse

    return scipy.sparse.csr_matrix((np.ones(len(columns)), np.asarray(columns), np.asarray(offsets)), shape=shape)


def _product_pattern(left, right):
    """The pattern of left @ right (scipy CSR of ones, columns sorted in each row): (offsets, columns)."""
    c = (left @ right).tocsr()
    c.sort_indices()
    return c.indptr.astype(np.int64), c.indices.astype(np.int64)


def _bsr(nrow, ncol, offsets, columns, block, device):
    """A zero ``warp.sparse`` BSR matrix of ``block`` blocks on the given pattern (rows sorted, columns
    sorted in each row), checked to keep that order."""
    rows = np.repeat(np.arange(nrow), np.diff(offsets))
    m = sparse.bsr_from_triplets(nrow, ncol, _ints(rows, device), _ints(columns, device),
                                 wp.zeros(len(columns), dtype=block, device=device),
                                 prune_numerical_zeros=False)
    if not np.array_equal(m.columns.numpy()[: len(columns)], columns):
        raise RuntimeError("warp.sparse ordered a multigrid operator's blocks unexpectedly")
    return m


class _Galerkin:
    """A_c = P^T (A P) for a fixed pattern of A and of P: the patterns of A P and A_c by scipy's symbolic
    product, then two products on the device (kernels sparse_product_blocks and
    sparse_transposed_product_blocks: one thread per block of the result; on the CPU the row-wise
    sparse_product_rows and sparse_transposed_product_rows; each block's terms in a fixed order, no
    float atomics) at each :meth:`launches`."""

    def __init__(self, a_offsets, a_columns, pro, coarse_block, device):
        n, nc = len(a_offsets) - 1, pro.nc
        A = _pattern(a_offsets, a_columns, (n, n))
        P = _pattern(pro.ptr, pro.cols_np, (n, nc))
        ap_offsets, ap_columns = _product_pattern(A, P)
        c_offsets, c_columns = _product_pattern(P.T.tocsr(), _pattern(ap_offsets, ap_columns, (n, nc)))
        dev = device
        self.a = (_ints(a_offsets, dev), _ints(a_columns, dev), _ints(np.arange(len(a_columns)), dev))
        self.ap = (_ints(ap_offsets, dev), _ints(ap_columns, dev))
        self.ap_rows = _ints(np.repeat(np.arange(n), np.diff(ap_offsets)), dev)
        self.c_rows = _ints(np.repeat(np.arange(nc), np.diff(c_offsets)), dev)
        self.pro = pro
        self.ap_values = wp.zeros(len(ap_columns), dtype=pro.matrix.values.dtype, device=dev)
        self.coarse_offsets, self.coarse_columns = c_offsets, c_columns
        self.coarse = _bsr(nc, nc, c_offsets, c_columns, coarse_block, dev)
        self.n, self.nc = n, nc

    def launches(self, a_values: wp.array, launch) -> None:
        """coarse.values = P^T A P for A's current values, by ``launch(kernel, dim, inputs, outputs)``:
        one thread per block of each product on a GPU, per row on the CPU (2.2x faster there at 256 x
        256; the same bits, each block's terms in the same order)."""
        pro, c, m = self.pro, self.coarse, self.pro.matrix
        if a_values.device.is_cpu:
            launch(kernels.sparse_product_rows, self.n,
                   [*self.a, m.offsets, m.columns, *self.ap, a_values, m.values], [self.ap_values])
            launch(kernels.sparse_transposed_product_rows, self.nc,
                   [*pro.transpose, *self.ap, c.offsets, c.columns, m.values, self.ap_values], [c.values])
            return
        launch(kernels.sparse_product_blocks, len(self.ap_values),
               [self.ap_rows, self.ap[1], *self.a, m.offsets, m.columns, a_values, m.values], [self.ap_values])
        launch(kernels.sparse_transposed_product_blocks, len(self.c_rows),
               [self.c_rows, c.columns, *pro.transpose, *self.ap, m.values, self.ap_values], [c.values])


class _Prolongator:
    """P = (I - W A) T on the fixed pattern of A T (T: the tentative prolongator on the pattern
    ``t_ptr``, ``t_cols``, its blocks ``t_values``: fixed for the translations, refilled from the
    positions at each refresh for the rigid-body modes; W = w D^-1 of the level), recomputed on the
    device at each refresh (kernel smoothed_prolongator_blocks), and the plan of its transpose for
    the GPU's restriction (kernel transposed_product; the CPU's scatters over P's rows)."""

    def __init__(self, a_offsets, a_columns, t_ptr, t_cols, t_values, nc, device):
        n = len(t_ptr) - 1
        dev = device
        t_ptr, t_cols = np.asarray(t_ptr, dtype=np.int64), np.asarray(t_cols, dtype=np.int64)
        offsets, cols = _product_pattern(_pattern(a_offsets, a_columns, (n, n)), _pattern(t_ptr, t_cols, (n, nc)))
        self.ptr, self.cols_np, self.nc = offsets, cols, nc
        self.a = (_ints(a_offsets, dev), _ints(a_columns, dev), _ints(np.arange(len(a_columns)), dev))
        self.t = (_ints(t_ptr, dev), _ints(t_cols, dev), t_values)
        self.matrix = _bsr(n, nc, offsets, cols, t_values.dtype, dev)
        rows = np.repeat(np.arange(n), np.diff(offsets))
        self.rows = _ints(rows, dev)
        by_col = np.argsort(cols, kind="stable")                         # the transpose: P's blocks by column
        t_offsets = np.zeros(nc + 1, dtype=np.int64)
        np.cumsum(np.bincount(cols, minlength=nc), out=t_offsets[1:])
        self.transpose = (_ints(t_offsets, dev), _ints(rows[by_col], dev), _ints(by_col, dev))
        self.nnz, self.n = len(cols), n

    def launches(self, a_values: wp.array, winv: wp.array, launch) -> None:
        """matrix.values = (I - W A) T for A's current values, by ``launch``."""
        m = self.matrix
        launch(kernels.smoothed_prolongator_blocks, self.nnz,
               [self.rows, m.columns, *self.a, self.t[0], self.t[1], a_values, self.t[2], winv], [m.values])


class Multigrid:
    """The smoothed-aggregation hierarchy of one system matrix and its V-cycle.

    The implicit solvers build it with :data:`OPTIONS` (``sweeps="auto"``, ``max_coarse=16``,
    ``max_sweeps=2``, the Chebyshev smoother, ...), the settings docs/solvers.md describes; the
    defaults below are the plain hierarchy's, for direct use and the tests.

    Args:
        matrix: The :class:`particledyn.assembly.SystemMatrix` (filled at the state the hierarchy is
            built from); level 0's operator is its ``matrix``, read in place at each refresh.
        free: The nails' filter S, shape [n] (the system's ``free``).
        positions: The particles' positions at that state [m], shape [n] vec3 (the rigid-body modes'
            rotations are about each aggregate's centroid; not read for ``near_null="translations"``).
        sweeps: Weighted block-Jacobi sweeps before and after each coarse correction at the finest
            level (the coarser ones: ``coarse_sweep_growth``), or "auto" (:func:`auto_sweeps`: 2 on a
            GPU, 1 on the CPU).
        max_coarse: Most blocks of the coarsest level (solved by its dense inverse).
        smoothing_weight: w / rho(D^-1 A) is the smoother's weight w at each level (4/3: the usual
            choice for Jacobi smoothing; rho estimated at set-up).
        coarse_sweep_growth: Each coarser level smooths this many times more (:meth:`level_sweeps`) ...
        max_sweeps: ... up to this many sweeps (the coarser levels' cap: the finest takes ``sweeps``).
        smoother: "chebyshev" (at the ``chebyshev_levels`` finest levels with 2 sweeps or more: the
            sweeps' factors of :meth:`sweep_factors`, a Chebyshev polynomial of D^-1 A of that
            degree on [a rho, rho], the same launches and bytes as the Jacobi sweeps) or "jacobi"
            (every sweep W = w D^-1). (The 1024 x 1024 hanging cloth's 14th step at 1/60 s, its
            peak, two finest sweeps: Jacobi 43 CG iterations, Chebyshev a = 0.3 / 0.2 / 0.15 / 0.1 /
            0.05: 37 / 35 / 34 / 33 / 33; on every level, a = 0.1: 33; three or four Jacobi sweeps:
            36 / 31.)
        chebyshev_lower: a, the lower end of the Chebyshev smoother's interval over rho, in (0, 1)
            (its polynomial stays below 1 in magnitude up to (1 + a) rho: a margin over the
            estimate of rho).
        chebyshev_levels: The levels (finest first) that take the Chebyshev smoother.
        row_threads: Threads per row of the coarse levels' products (smoother, residual, the
            coarsest inverse) and per column of every restriction (kernels/solvers/multigrid_rows.py,
            a tile sum combining them): 1 (one thread walks the row), or e.g. 32 (one warp) where a
            row's chain of dependent loads is the kernel's time (a GPU's tiny coarse levels); "auto":
            32 on a GPU, 1 on the CPU.
        strength: The strength-of-connection threshold theta: only 0 (every coupling between free
            particles joins aggregates; anything else raises ValueError).
        max_levels: Most levels.
        near_null: "rigid" (translations and rotations, 6 unknowns a coarse node), "translations"
            (3 unknowns a coarse node, T fixed at the set-up) or "auto" (:func:`auto_near_null`):
            "rigid", except "translations" on a CUDA device in float32 with
            ``coarse_precision="same"``. (On an H100 the rigid hierarchy's float32 CG, its Galerkin
            products in float32, stalled at a relative residual of 1.3e-4 in the 1024 x 1024
            hanging cloth's 17th step, where translations converge; at 256 and 512 it converged in
            17-19 iterations a step. On the CPU rigid halves the iterations: see
            docs/performance.md.)
        coarse_graph: The graph aggregated at the coarse levels: "tentative" (the aggregates'
            adjacency in the finer level's graph) or "galerkin" (the coarse operator's pattern).
        coarse_precision: "same" (every level in the matrix's precision), "products" (every product
            of the refresh in float64: P_l, A P, P^T A P and W_l from float64 copies of the blocks, the
            V-cycle's operators and P_l then cast to the matrix's precision) or "float64" (that, and
            the coarse levels' V-cycle work in float64 too: operators, smoothers, vectors; only the
            finest level's smoother, residual, P and P^T stay float32). Against the rigid-body modes'
            float32 cancellations: their coarse operators sum large terms (h^2 K of the springs) to
            small ones (a rotation is nearly in K's null space). "auto": :func:`auto_coarse_precision`
            ("products" for the rigid-body modes in float32).

    Attributes:
        levels: The levels, finest first; ``levels[l].n`` blocks each.
        setup_seconds: Wall time of the set-up [s]: ``plan_seconds`` of host work (aggregation, the
            tentative prolongators, the patterns, the uploads), then the first refresh with each
            level's rho(D^-1 A) estimate (device work); ``refresh_seconds`` of the last refresh.
    """

    def __init__(self, matrix, free: wp.array, positions: wp.array | None = None, *, sweeps: "int | str" = 1,
                 max_coarse: int = 64, smoothing_weight: float = 4.0 / 3.0, strength: float = 0.0,
                 coarse_sweep_growth: int = 2, max_levels: int = 12, near_null: str = "auto",
                 coarse_graph: str = "tentative", max_sweeps: int = 8, coarse_precision: str = "auto",
                 row_threads: "int | str" = "auto", smoother: str = "chebyshev", chebyshev_lower: float = 0.1,
                 chebyshev_levels: int = 1):
        t0 = time.perf_counter()
        A0 = matrix.matrix
        self.device = A0.values.device
        self.precision = _precision_of(A0)
        if sweeps == "auto":
            sweeps = auto_sweeps(self.device)
        self.free, self.sweeps, self.weight = free, max(1, int(sweeps)), float(smoothing_weight)
        self.growth = max(1, int(coarse_sweep_growth))
        self.max_sweeps = max(1, int(max_sweeps))
        if smoother not in ("jacobi", "chebyshev"):
            raise ValueError(f"smoother {smoother!r}: 'jacobi' or 'chebyshev'")
        if not 0.0 < float(chebyshev_lower) < 1.0:
            raise ValueError(f"chebyshev_lower {chebyshev_lower!r}: in (0, 1)")
        self.smoother, self.chebyshev_lower = smoother, float(chebyshev_lower)
        self.chebyshev_levels = int(chebyshev_levels)
        if row_threads == "auto":  # a warp a row on a GPU (1.85x faster a step at 1024 x 1024 on an H100), one thread on the CPU
            row_threads = 1 if wp.get_device(self.device).is_cpu else 32
        self.row_threads = max(1, int(row_threads))
        if float(strength) != 0.0:
            raise ValueError(f"strength {strength}: only 0 (every coupling between free particles joins aggregates) "
                             "is supported")
        if near_null not in ("rigid", "translations", "auto"):
            raise ValueError(f"near_null {near_null!r}: 'rigid', 'translations' or 'auto'")
        if coarse_precision not in ("auto", "same", "products", "float64"):
            raise ValueError(f"coarse_precision {coarse_precision!r}: 'auto', 'same', 'products' or 'float64'")
        if near_null == "auto":
            near_null = auto_near_null(self.device, self.precision, coarse_precision)
        if coarse_precision == "auto":
            coarse_precision = auto_coarse_precision(near_null == "rigid", self.precision)
        if coarse_graph not in ("tentative", "galerkin"):
            raise ValueError(f"coarse_graph {coarse_graph!r}: 'tentative' or 'galerkin'")
        self.rigid = near_null == "rigid"
        if self.rigid and positions is None:
            raise ValueError("near_null 'rigid' needs the particles' positions")
        p, dev = self.precision, self.device
        from ..precision import resolve_precision

        f64 = resolve_precision("float64")
        pc = f64 if coarse_precision != "same" else p      # the refresh's products (P_l, A P, P^T A P)
        pv = f64 if coarse_precision == "float64" else p   # the coarse levels' V-cycle work
        self.coarse_precision, self.refresh_precision = pv, pc
        self.mixed = pc.name != p.name
        n = A0.nrow
        self.levels = [_Level(A0, n, 3, p, dev)]
        # each level's blocks as the refresh reads them (A_ref: A itself, or a float64 copy) and the
        # weighted inverse diagonal the prolongator reads (winv_ref)
        self.levels[0].A_ref, self.levels[0].winv_ref = self._refresh_copies(self.levels[0], pc)
        # level 0's graph: every coupling between free particles (a nailed row is filtered to its
        # diagonal: an isolated node, in no aggregate)
        offsets, columns = A0.offsets.numpy()[: n + 1].astype(np.int64), A0.columns.numpy()[: A0.nnz].astype(np.int64)
        free_np = free.numpy() != 0
        rows = np.repeat(np.arange(n), np.diff(offsets))
        keep = free_np[rows] & free_np[columns]
        candidates = np.ones(n)  # the translations' weight b_i of each block (b_i I), PyAMG's candidates
        graph = (np.concatenate([[0], np.cumsum(np.bincount(rows[keep], minlength=n))]), columns[keep])
        bs_coarse = 6 if self.rigid else 3
        while n > int(max_coarse) and len(self.levels) < int(max_levels):
            aggregate = _standard_aggregation(*graph, n)
            nc = int(aggregate.max()) + 1 if aggregate.size else 0
            if nc == 0 or nc >= n:
                break
            level = self.levels[-1]
            A = level.A_ref
            if self.rigid:  # T's blocks from the positions at each refresh
                t_ptr, t_cols, member_offsets, members = _rigid_pattern(aggregate, nc)
                t_values = wp.zeros(len(t_cols), dtype=_block(level.bs, 6, pc), device=dev)
                level.members = (_ints(member_offsets, dev), _ints(members, dev))
            else:
                T, candidates = _tentative(aggregate, candidates, nc, p)
                t_ptr, t_cols = T.indptr, T.indices
                t_values = wp.array(T.data.astype(pc.np_dtype), dtype=pc.mat33, device=dev)
            a_offsets, a_columns = A.offsets.numpy()[: level.n + 1], A.columns.numpy()[: A.nnz]
            level.prolongator = pro = _Prolongator(a_offsets, a_columns, t_ptr, t_cols, t_values, nc, dev)
            level.P = pro.matrix
            level.P_cycle, level.restrict_values = pro.matrix, pro.matrix.values
            if level.precision.name != pc.name:  # the V-cycle's P, P^T in the level's precision (a cast copy)
                level.P_cycle = _bsr(level.n, nc, pro.ptr, pro.cols_np, _block(level.bs, bs_coarse, level.precision),
                                     dev)
                level.restrict_values = level.P_cycle.values
            if pv.name != level.precision.name:  # the restriction's and prolongation's vectors, cast across
                level.to_coarse = wp.zeros(nc, dtype=_vector(bs_coarse, level.precision), device=dev)
                level.from_coarse = wp.zeros(nc, dtype=_vector(bs_coarse, level.precision), device=dev)
            level.galerkin = gal = _Galerkin(a_offsets, a_columns, pro, _block(bs_coarse, bs_coarse, pc), dev)
            coarse_level = _Level(gal.coarse, nc, bs_coarse, pv, dev)
            if pv.name != pc.name:  # the V-cycle's operator: a copy of the Galerkin product in its precision
                coarse_level.A = _bsr(nc, nc, gal.coarse_offsets, gal.coarse_columns, _block(bs_coarse, bs_coarse, pv),
                                      dev)
            coarse_level.A_ref, coarse_level.winv_ref = gal.coarse, coarse_level.winv
            if pv.name != pc.name:
                coarse_level.winv_ref = wp.zeros(nc, dtype=_block(bs_coarse, bs_coarse, pc), device=dev)
            self.levels.append(coarse_level)
            if coarse_graph == "galerkin":  # the next graph: the coarse operator's pattern
                graph = (gal.coarse_offsets, gal.coarse_columns)
            else:  # the aggregates' adjacency in this level's graph (Agg^T G Agg): sparser, gentler coarsening
                agg = _pattern(t_ptr, t_cols, (n, nc))
                g = (agg.T @ _pattern(*graph, (n, n)) @ agg).tocsr()
                g.sort_indices()
                graph = (g.indptr.astype(np.int64), g.indices.astype(np.int64))
            n = nc
        if self.rigid:  # (level 0's positions: the refresh's, in the coarse levels' precision)
            self.levels[0].spread = wp.zeros(self.levels[0].n, dtype=pc.scalar, device=dev)
            for level in self.levels[1:]:
                level.positions = wp.zeros(level.n, dtype=pc.vec3, device=dev)
                level.spread = wp.zeros(level.n, dtype=pc.scalar, device=dev)
        coarse = self.levels[-1]
        nc, bs = coarse.n, coarse.bs
        rows, cols = np.divmod(np.arange(nc * nc), nc)
        coarse.inverse = sparse.bsr_from_triplets(
            nc, nc, wp.array(rows.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(cols.astype(np.int32), dtype=wp.int32, device=dev),
            wp.zeros(nc * nc, dtype=_block(bs, bs, coarse.precision), device=dev), prune_numerical_zeros=False)
        self.matrix, self.key, self.calls = matrix, None, 0
        self.fine = None
        self._refresh_launches = None
        self.refresh_seconds = 0.0
        self.plan_seconds = time.perf_counter() - t0
        self.refresh(positions, estimate=True)
        self.setup_seconds = time.perf_counter() - t0

    @staticmethod
    def cg_kernels(precision, cpu: bool):
        """(first_direction, dot_rz, matrix_product): the kernels that put the V-cycle into the PCG."""
        return kernels.multigrid_cg_kernels(precision, cpu)

    @property
    def operator_complexity(self) -> float:
        """Blocks of every level's operator over the finest level's."""
        return sum(level.A.nnz for level in self.levels) / self.levels[0].A.nnz

    def nbytes(self) -> int:
        """Device memory of the hierarchy [bytes]: operators, prolongators, restrictions, inverse
        diagonals, the coarsest inverse and the level vectors (level 0's operator excluded: the
        system matrix's)."""
        total = 0
        for l, level in enumerate(self.levels):
            bs, s = level.bs, level.precision.np_dtype().itemsize
            if l > 0:
                total += level.A.nnz * (bs * bs * s + 4) + 4 * (level.n + 1)
            if level.P is not None:  # P and T (one block a node), P's transposed pattern (row and block index)
                pb = bs * self.levels[l + 1].bs * s
                total += level.P.nnz * (pb + 4 + 8) + 4 * (level.P.nrow + level.P.ncol + 2) + level.n * (pb + 8)
            total += level.n * (bs * bs * s + 5 * bs * s)
        coarse = self.levels[-1]
        for l, level in enumerate(self.levels):  # (mixed precision) the refresh's float64 copies
            if level.A_ref is not level.A:
                total += level.A_ref.nnz * level.bs ** 2 * 8 + level.n * level.bs ** 2 * 8
            if level.P is not None and level.P_cycle is not level.P:
                total += level.P.nnz * level.bs * self.levels[l + 1].bs * level.precision.np_dtype().itemsize
        return total + coarse.n ** 2 * (coarse.bs ** 2 * s + 4)

    def refresh(self, positions: wp.array | None = None, estimate: bool = False) -> None:
        """Recomputes the coarse operators A_(l+1) = R_l A_l P_l from level 0's current values (and for
        the rigid-body modes, the tentative prolongators from the particles' ``positions``, shape [n]
        vec3: the rotations about each aggregate's current centroid), every level's W = w D^-1 and the
        coarsest level's dense inverse (one host round trip, small); with ``estimate`` (the set-up)
        first each level's weight w = smoothing_weight / rho(D^-1 A). The device's launches are
        recorded at the first refresh after the set-up and replayed (no per-launch argument parsing)."""
        t0 = time.perf_counter()
        if self.rigid:
            if positions is None:
                raise ValueError("the rigid-body modes' refresh needs the particles' positions")
            level0 = self.levels[0]
            if level0.positions is None:
                level0.positions = wp.zeros(positions.shape[0], dtype=self.refresh_precision.vec3, device=self.device)
            if level0.positions.dtype == positions.dtype:
                wp.copy(level0.positions, positions)
            else:
                typed_launch(kernels.cast, dim=positions.shape[0], inputs=[positions], outputs=[level0.positions],
                        device=self.device)
        if estimate:
            self._device_refresh(self._run, estimate=True)
        else:
            if getattr(self, "_refresh_launches", None) is None:
                launches = []
                self._device_refresh(self._recorder(launches))
                self._refresh_launches = launches
            for launch in self._refresh_launches:
                launch()
        self._coarse_inverse()
        self.refresh_seconds = time.perf_counter() - t0

    def refresh_finest(self) -> None:
        """W_0 = w_0 D_0^-1 from level 0's current values only, between refreshes: the finest level's
        smoother must follow the current matrix (which the V-cycle's finest level applies) to converge,
        so the V-cycle stays positive definite; the coarse levels' operators and smoothers are each
        other's (their last refresh), so a stale coarse level costs iterations, not definiteness."""
        level = self.levels[0]
        self._inverse_diagonal(level, level.omega)

    def _device_refresh(self, launch, estimate: bool = False) -> None:
        """The refresh's device work level by level, by ``launch(kernel, dim, inputs, outputs)``: W_l,
        T_l (rigid-body modes), P_l, A_(l+1); with ``estimate`` (launches run, not recorded) each
        level's smoother weight first."""
        for l, level in enumerate(self.levels):
            A, winv = level.A_ref, level.winv_ref
            if A is not level.A:  # (mixed precision) level 0's float64 copy, or a coarse level's V-cycle copy
                src, dst = (level.A, A) if l == 0 else (A, level.A)
                launch(kernels.cast, A.nnz, [src.values], [dst.values])
            if estimate:
                level.omega = self.weight / self._rho_dinv_a(level)
            self._inverse_diagonal(level, level.omega, launch)
            if winv is not level.winv:
                self._inverse_diagonal(level, level.omega, launch, A=A, out=winv)
            if l < len(self.levels) - 1:  # T_l (rigid), P_l = (I - W_l A_l) T_l, then A_(l+1) = P_l^T A_l P_l
                if self.rigid:
                    self._rigid_tentative(l, launch)
                level.prolongator.launches(A.values, winv, launch)
                level.galerkin.launches(A.values, launch)
                if level.P_cycle is not level.P:  # the V-cycle's copy of P_l in level l's precision
                    launch(kernels.cast, level.P.nnz, [level.P.values], [level.P_cycle.values])

    def _coarse_inverse(self) -> None:
        """The coarsest level's dense inverse, on the host in float64 (the pseudo-inverse: an unknown
        the level does not reach, a rotation an aggregate does not span, 0 there)."""
        coarse = self.levels[-1]
        nc, A, bs = coarse.n, coarse.A_ref, coarse.bs
        dense = np.zeros((nc, bs, nc, bs))
        offsets, columns = A.offsets.numpy()[: nc + 1], A.columns.numpy()[: A.nnz]
        rows = np.repeat(np.arange(nc), np.diff(offsets))
        dense[rows, :, columns, :] = A.values.numpy()[: A.nnz].astype(np.float64)
        dense = dense.reshape(bs * nc, bs * nc)
        inv = _spd_inverse(dense)
        inv = inv.reshape(nc, bs, nc, bs).transpose(0, 2, 1, 3)
        coarse.inverse.values.assign(inv.reshape(nc * nc, bs, bs).astype(coarse.precision.np_dtype))

    def _refresh_copies(self, level, pc):
        """(A_ref, winv_ref) of ``level`` for the refresh in precision ``pc``: its own A and W, or float64
        copies of them (the same pattern)."""
        if level.precision.name == pc.name:
            return level.A, level.winv
        A, n = level.A, level.n
        copy = _bsr(n, n, A.offsets.numpy()[: n + 1], A.columns.numpy()[: A.nnz], _block(level.bs, level.bs, pc),
                    self.device)
        return copy, wp.zeros(n, dtype=_block(level.bs, level.bs, pc), device=self.device)

    def _recorder(self, launches: list):
        """A ``launch(kernel, dim, inputs, outputs)`` that records into ``launches`` (kernel None: zero
        inputs[0])."""

        def record(kernel, dim, inputs, outputs, block_dim=None):
            if kernel is None:
                launches.append(inputs[0].zero_)
                return
            launches.append(typed_launch(kernel, dim, inputs, outputs, block_dim, device=self.device, record_cmd=True).launch)

        return record

    def _inverse_diagonal(self, level, omega: float, launch=None, A=None, out=None) -> None:
        """level.winv = omega D^-1 of level.A (or ``out`` of ``A``: level 0's float64 copy; 6x6 blocks:
        the pseudo-inverse of kernel weighted_inverse_diagonal6)."""
        A = level.A if A is None else A
        out = level.winv if out is None else out
        scalar = A.scalar_type
        launch = launch or self._run
        if level.bs == 3:
            launch(kernels.weighted_inverse_diagonal, level.n, [A.offsets, A.columns, A.values, scalar(omega)], [out])
        else:
            drop = 1e-5 if scalar is wp.float32 else 1e-12
            launch(kernels.weighted_inverse_diagonal6, level.n, [A.offsets, A.columns, A.values, scalar(omega),
                                                                 scalar(drop)], [out])

    def _rigid_tentative(self, l: int, launch) -> None:
        """The next level's positions and spreads (its aggregates' centroids and rms radii) and T_l's
        blocks of the rigid-body modes, from level l's positions."""
        level, nxt = self.levels[l], self.levels[l + 1]
        t_offsets, t_columns, t_values = level.prolongator.t
        launch(kernels.aggregate_centroids, nxt.n, [*level.members, level.positions, level.spread],
               [nxt.positions, nxt.spread])
        if l == 0:
            launch(kernels.rigid_tentative_fine, level.n, [t_offsets, t_columns, level.positions, nxt.positions,
                                                           nxt.spread], [t_values])
        else:
            launch(kernels.rigid_tentative_coarse, level.n, [t_offsets, t_columns, level.positions, level.spread,
                                                             nxt.positions, nxt.spread], [t_values])

    def _rho_dinv_a(self, level, iterations: int = 20, seed: int = 0) -> float:
        """An estimate of the spectral radius of D^-1 A at ``level`` (D: its 3x3 diagonal blocks) by
        power iteration on the device (normalized on the host every 5 iterations), 5% above the last
        Rayleigh quotient."""
        dev, s, A, n = self.device, level.precision.scalar, level.A, level.n
        self._inverse_diagonal(level, 1.0)
        x = np.random.default_rng(seed).standard_normal((n, level.bs))
        level.x.assign(x.astype(level.precision.np_dtype))
        lam = 1.0
        for k in range(iterations):
            last = k == iterations - 1
            if k % 5 == 0 or last:
                x = level.x.numpy().astype(np.float64)
                norm = max(float(np.linalg.norm(x)), 1e-300)
                level.x.assign((x / norm).astype(level.precision.np_dtype))
            typed_launch(kernels.product, dim=n, inputs=[A.offsets, A.columns, A.values, level.x, s(1.0), s(0.0)],
                      outputs=[level.y], device=dev)
            typed_launch(kernels.smooth_from_zero, dim=n, inputs=[level.winv, level.y, s(1.0)], outputs=[level.x], device=dev)
            if last:
                lam = float(np.linalg.norm(level.x.numpy().astype(np.float64)))
        level.x.zero_()
        level.y.zero_()
        return 1.05 * lam

    @property
    def block_sizes(self) -> list[int]:
        """Each level's unknowns a node (3: the finest level; 6: rigid-body modes' coarse levels)."""
        return [level.bs for level in self.levels]

    def apply(self, r: wp.array, z: wp.array) -> None:
        """z = B r, one V-cycle (B symmetric positive definite on the free subspace; nailed rows 0)."""
        self._cycle(0, r, z, self._run)
        if self.fine is None:  # (the matrix-free finest smoother writes S (...): nailed rows 0 already)
            self._run(kernels.filter_vector, self.levels[0].n, [self.free], [z])

    def recorded(self, r: wp.array, z: wp.array) -> list:
        """The launches of :meth:`apply` (z = B r for these arrays), recorded (``record_cmd``) for the
        PCG's device loop: the same kernels and arguments, so the same bits; made again when the
        finest level's binding (``fine.bind``) changed."""
        key = (id(r), id(z), None if self.fine is None else (id(self.fine), self.fine.version))
        got = getattr(self, "_recorded", None)
        if got is not None and got[0] == key:
            return got[1]
        launches = []
        record = self._recorder(launches)
        self._cycle(0, r, z, record)
        if self.fine is None:  # (the matrix-free finest smoother writes S (...): nailed rows 0 already)
            record(kernels.filter_vector, self.levels[0].n, [self.free], [z])
        self._recorded = (key, launches)
        return launches

    def _run(self, kernel, dim, inputs, outputs, block_dim: int | None = None) -> None:
        """Launches ``kernel`` (None: zeroes inputs[0]; ``block_dim``: a tiled launch of dim blocks)."""
        if kernel is None:
            inputs[0].zero_()
            return
        typed_launch(kernel, dim, inputs, outputs, block_dim, device=self.device)

    def level_sweeps(self, l: int) -> int:
        """Smoothing sweeps before (and after) the coarse correction at level l: ``sweeps`` at the
        finest, then ``sweeps`` times ``coarse_sweep_growth``^l, at most ``max_sweeps`` (a coarse level
        is ~10x smaller in blocks, but its 6 x 6 blocks of ~30 neighbours make a row heavier than the
        finest level's matrix-free one: each sweep is a launch and, at level 1, a large share of the
        V-cycle's bytes)."""
        if l == 0:
            return int(self.sweeps)
        return int(min(self.max_sweeps, self.sweeps * self.growth ** l))

    def sweep_factors(self, l: int) -> tuple:
        """Each pre-smoothing sweep's factor c_k at level l (the post-smoothing takes them in the
        reverse order), :meth:`level_sweeps` of them: 1 each for weighted block Jacobi (every sweep
        W = w D^-1); for ``smoother="chebyshev"`` (at the ``chebyshev_levels`` finest levels) the
        Chebyshev smoother of that degree on [a rho, rho] (rho: the level's estimate of rho(D^-1 A), a:
        ``chebyshev_lower``) as Richardson sweeps of W at the polynomial's roots theta_k,
        c_k = 1 / (theta_k w rho) (one sweep stays Jacobi's w: degree 1 on [rho / 2, rho])."""
        k = self.level_sweeps(l)
        if self.smoother != "chebyshev" or l >= self.chebyshev_levels or k < 2:
            return (1.0,) * k
        a = self.chebyshev_lower
        theta = 0.5 * (1.0 + a) + 0.5 * (1.0 - a) * np.cos(np.pi * (2.0 * np.arange(1, k + 1) - 1.0) / (2.0 * k))
        return tuple(float(1.0 / (t * self.weight)) for t in theta)

    def _cycle(self, l: int, b: wp.array, out: wp.array, launch) -> None:
        """out = level l's V-cycle of b (out is none of the level's own buffers x, y); each kernel by
        ``launch(kernel, dim, inputs, outputs)`` (run or recorded)."""
        level = self.levels[l]
        n, A, s = level.n, level.A, level.precision.scalar
        K, tiled = kernels, {}
        if self.row_threads > 1:  # (a block of threads per row or column: kernels/solvers/multigrid_rows.py)
            from ..kernels.solvers import multigrid_rows as K  # noqa: N812
            tiled = {"block_dim": self.row_threads}
        if l == len(self.levels) - 1:
            inv = level.inverse
            launch(K.product, n, [inv.offsets, inv.columns, inv.values, b, s(1.0), s(0.0)], [out], **tiled)
            return
        fine = self.fine if l == 0 else None
        if fine is not None:  # the finest level matrix-free (the system's product, no assembled blocks)
            smooth = lambda src, dst, c: fine.smooth(level.winv, b, src, dst, launch, c)  # noqa: E731
            residual = lambda src, dst: fine.residual(level.winv, b, src, dst, launch)  # noqa: E731
        else:
            csr = [A.offsets, A.columns, A.values, level.winv, b]
            smooth = lambda src, dst, c: launch(K.smooth, n, [*csr, src, c], [dst], **tiled)  # noqa: E731
            residual = lambda src, dst: launch(K.residual, n, [A.offsets, A.columns, A.values, b, src],  # noqa: E731
                                               [dst], **tiled)
        # pre-smoothing: x = c_1 W b, then x += c_k W (b - A x) (Jacobi sweeps between the buffers x and y;
        # c_k: the sweeps' factors, :meth:`sweep_factors`)
        x, y = level.x, level.y
        factors = [s(c) for c in self.sweep_factors(l)]
        sweeps = len(factors)
        launch(kernels.smooth_from_zero, n, [level.winv, b, factors[0]], [x])
        for k in range(1, sweeps):
            smooth(x, y, factors[k])
            x, y = y, x
        # coarse correction: x += P (next level's V-cycle of R (b - A x))
        nxt = self.levels[l + 1]
        residual(x, level.r)
        P = level.P_cycle
        pro = level.prolongator

        def restrict(dst):  # dst = P^T r: on the CPU one thread's scatter over P's rows (the same bits)
            if self.device.is_cpu:
                launch(kernels.scattered_transposed_product, 1,
                       [n, pro.nc, P.offsets, P.columns, level.restrict_values, level.r], [dst])
            else:
                launch(K.transposed_product, pro.nc, [*pro.transpose, level.restrict_values, level.r], [dst], **tiled)

        if level.to_coarse is None:
            restrict(nxt.b)
            self._cycle(l + 1, nxt.b, nxt.e, launch)
            launch(kernels.product, n, [P.offsets, P.columns, P.values, nxt.e, s(1.0), s(1.0)], [x])
        else:  # (mixed precision) R r and P e in this level's precision, cast to and from the next level's
            restrict(level.to_coarse)
            launch(kernels.cast, pro.nc, [level.to_coarse], [nxt.b])
            self._cycle(l + 1, nxt.b, nxt.e, launch)
            launch(kernels.cast, pro.nc, [nxt.e], [level.from_coarse])
            launch(kernels.product, n, [P.offsets, P.columns, P.values, level.from_coarse, s(1.0), s(1.0)], [x])
        # post-smoothing, the same sweeps in the reverse order (the pre-smoother's adjoint), the last one into out
        for k in range(sweeps):
            dst = out if k == sweeps - 1 else y
            smooth(x, dst, factors[sweeps - 1 - k])
            x, y = dst, x


class FineLevel:
    """The finest level's products without the assembled matrix: the system's matrix-free product
    A y = M y + kx df/dx y + kv df/dv y (the fused implicit step's: its generated Jacobian terms, and
    on the CPU their scatter pass first), for the V-cycle's smoother and residual and the CG's q = S A p.

    Args:
        system: The system (its forces' Jacobian terms are composed once, ``compose_jacobians``).
        ev: Its fused evaluation (``kernels.fused.evaluation``); ``jac`` its Jacobian composition.
    """

    def __init__(self, system, ev, jac):
        from ..kernels.solvers import implicit as implicit_kernels

        self.system, self.ev, self.jac = system, ev, jac
        with one_module("multigrid_fine", (ev.key, jac.key)):  # (its kernels, made together: one module)
            self.smooth_kernel, self.residual_kernel = kernels.fine_kernels(ev, jac)
            self.scatter = None
            if jac.scatter_count:
                self.scatter = made_once(("scatter", ev.key, jac.key),
                                         lambda: implicit_kernels.make_jacobian_scatter(ev, jac))
            pcg = pcg_kernels(system.precision, system.device.is_cpu)
            #: The CG's q = S A p, matrix-free (the fused implicit step's product).
            self.product = made_once(("product", ev.key, jac.key, pcg.block),
                                     lambda: implicit_kernels.make_implicit_product(ev, jac, pcg))
        self._go = wp.zeros(1, dtype=wp.int32, device=system.device)
        self.x = self.v = None
        self.kx = self.kv = ev.scalar(0.0)
        self.version = 0

    def bind(self, state: wp.array, kx: float, kv: float) -> None:
        """The state (phase-space, ``get_state``'s layout) and weights of the products that follow."""
        x, v = self.system.views(state)
        kx, kv = self.ev.scalar(kx), self.ev.scalar(kv)
        if self.x is None or (x.ptr, v.ptr, float(kx), float(kv)) != (self.x.ptr, self.v.ptr, float(self.kx),
                                                                       float(self.kv)):
            self.version += 1
        self.x, self.v, self.kx, self.kv = x, v, kx, kv

    def scatter_launches(self, y: wp.array, guard: wp.array | None = None, go: int = 0) -> list:
        """The scatter terms' pass for products with ``y`` (zero the accumulators, then every element;
        nothing unless guard[0] == go); empty without scatter terms."""
        if self.scatter is None:
            return []
        guard = self._go if guard is None else guard
        launch = wp.launch(self.scatter, dim=self.jac.scatter_count,
                           inputs=[self.jac.value, guard, go, self.x, self.v, y, self.kx, self.kv],
                           device=self.system.device, record_cmd=True).launch
        return [acc.zero_ for acc in self.jac.accumulators] + [launch]

    def _run(self, kernel, inputs, y, out, launch) -> None:
        if self.scatter is not None:  # the scatter pass first (the CPU's), recorded with the rest
            for acc in self.jac.accumulators:
                launch(None, 0, [acc], [])
            launch(self.scatter, self.jac.scatter_count, [self.jac.value, self._go, 0, self.x, self.v, y, self.kx,
                                                          self.kv], [])
        launch(kernel, self.system.particle_count, inputs, [out])

    def smooth(self, winv: wp.array, b: wp.array, y: wp.array, out: wp.array, launch, c=None) -> None:
        """out = S (y + c W (b - A y)) (c: the sweep's factor, default 1), by ``launch(kernel, dim, inputs,
        outputs)`` (kernel None: zero inputs[0])."""
        sy = self.system
        c = self.ev.scalar(1.0 if c is None else c)
        self._run(self.smooth_kernel, [sy.mass, sy.free, self.jac.value, winv, self.x, self.v, self.kx, self.kv, b, y,
                                       c], y, out, launch)

    def residual(self, winv: wp.array, b: wp.array, y: wp.array, out: wp.array, launch) -> None:
        """out = S (b - A y), by ``launch`` (``winv``: the level's, not read; the smoother's kernel's
        arguments)."""
        sy = self.system
        self._run(self.residual_kernel, [sy.mass, sy.free, self.jac.value, winv, self.x, self.v, self.kx, self.kv, b,
                                         y, self.ev.scalar(1.0)], y, out, launch)


def auto_near_null(device, precision, coarse_precision: str = "auto") -> str:
    """``near_null="auto"``'s pick: "rigid", except "translations" on a CUDA device in float32 with the
    refresh's products in float32 (``coarse_precision="same"``: there the rigid hierarchy's float32 CG
    was seen to stall on a folding 1024 x 1024 cloth; its float32 Galerkin products were the cause
    seen on the CPU, see :func:`auto_coarse_precision`)."""
    same = coarse_precision == "same"
    return "translations" if device.is_cuda and precision.scalar == wp.float32 and same else "rigid"


def planned_near_null(system) -> str:
    """The near-null modes ("rigid" or "translations") that the implicit solvers' hierarchy (:data:`OPTIONS`)
    takes on ``system``'s device and precision."""
    near_null = OPTIONS.get("near_null", "auto")
    if near_null != "auto":
        return near_null
    device = system.device if hasattr(system.device, "is_cuda") else wp.get_device(system.device)
    return auto_near_null(device, system.precision, OPTIONS.get("coarse_precision", "auto"))


def auto_sweeps(device) -> int:
    """``sweeps="auto"``'s pick: the finest level's smoothing sweeps before and after the coarse
    correction, 2 on a GPU, 1 on the CPU. (The hanging cloth at one step a frame, 1/60 s, float32,
    rigid modes, first 20 steps on the CPU: 2 sweeps take 12.1 / 21 CG iterations a step (mean /
    max) against 15.9 / 30 at 256 x 256 and 14.5 / 20 against 19.4 / 30 at 512 x 512; a sweep of
    the finest level is one more matrix-free product, +13 % of a CG iteration's bytes at 256 and 512
    but ~+25 % of its CPU time, where the matrix-free product's arithmetic is the iteration's cost:
    there fewer iterations at dearer ones is no gain.)"""
    return 2 if wp.get_device(device).is_cuda else 1


#: The finest level's products in the implicit solvers' V-cycle (smoother, residual) and CG
#: (q = S A p): "matrix-free" (the system's fused Jacobian terms, :class:`FineLevel`), "assembled"
#: (the system matrix's blocks, which the refresh fills at every step anyway) or "auto"
#: (:func:`auto_fine_level`).
FINE_LEVEL = "auto"


def auto_fine_level(device) -> str:
    """``FINE_LEVEL="auto"``'s pick: "matrix-free" on a GPU, "assembled" on the CPU. (On the CPU the
    matrix-free product is a scatter pass over the springs, each spring's Jacobian recomputed, then
    a gather: the 256 x 256 hanging cloth at 1/60 s took 0.586 / 0.605 s of process time a step with
    the assembled finest level against 0.646 / 0.668 s matrix-free, two alternating pairs, the same
    CG iterations. On a GPU the matrix-free product reads ~108 B a particle where the assembled
    row's ~13 3x3 blocks and their columns are ~520 B.)"""
    return "assembled" if wp.get_device(device).is_cpu else "matrix-free"


def planned_fine_level(system) -> str:
    """The finest level ("matrix-free" or "assembled") that the implicit solvers' multigrid takes on
    ``system``'s device (:data:`FINE_LEVEL`)."""
    if FINE_LEVEL != "auto":
        return FINE_LEVEL
    return auto_fine_level(system.device if hasattr(system.device, "is_cuda") else wp.get_device(system.device))


def auto_coarse_precision(rigid: bool, precision) -> str:
    """``coarse_precision="auto"``'s pick: "products" (the refresh in float64) for the rigid-body modes
    in float32, else "same". (The 64 x 64 hanging cloth at omega_max dt = 1000, float32, rigid modes:
    with float32 Galerkin products its 6th step stalled, relative residual 4.9e-6 after 300 CG
    iterations, with up to 8 sweeps a level, and took 32 with up to 2; with float64 ones 20, as many
    as the float64 solve.)"""
    return "products" if rigid and precision.scalar == wp.float32 else "same"


def _precision_of(A):
    """The particledyn Precision of a BSR matrix's blocks."""
    from ..precision import resolve_precision

    return resolve_precision("float64" if A.scalar_type is wp.float64 else "float32")


#: The hierarchy's options (:class:`Multigrid`'s keyword arguments) that the implicit solvers use.
#: (At most 2 sweeps a level: on the CPU at 128 x 128 and 256 x 256, omega_max dt 200 and 1000, the
#: same CG iterations a step as up to 8 (+0.2 a step on average over 40 steps at 1000), for about half
#: the V-cycle's launches at 1024 x 1024: 42 instead of 82.)
OPTIONS = {"sweeps": "auto", "max_coarse": 16, "smoothing_weight": 4.0 / 3.0, "coarse_sweep_growth": 2, "max_sweeps": 2,
           "coarse_precision": "auto", "row_threads": "auto", "smoother": "chebyshev", "chebyshev_lower": 0.1}

#: "auto" picks the multigrid for more than this many particles (at 64 x 64 and omega_max dt = 200 on
#: the CPU the two take the same time a step: block Jacobi 250 cheap iterations inside the fused step,
#: the multigrid 30 of a V-cycle each; at 128 x 128 and beyond the multigrid is faster) ...
MULTIGRID_MIN_PARTICLES = 4096
#: ... and steps of at least this omega_max dt (block Jacobi's iterations grow as omega_max dt).
MULTIGRID_MIN_OMEGA_DT = 20.0


def multigrid_pays(system, dt: float) -> bool:
    """Whether the multigrid preconditioner is expected to be faster than block Jacobi on ``system`` at
    ``dt``: a large system (more than :data:`MULTIGRID_MIN_PARTICLES`) at a stiff step
    (:data:`MULTIGRID_MIN_OMEGA_DT`), and PyAMG installed."""
    if system.particle_count <= MULTIGRID_MIN_PARTICLES:
        return False
    if not system.omega_max() * float(dt) >= MULTIGRID_MIN_OMEGA_DT:
        return False
    try:
        import pyamg  # noqa: F401
    except ImportError:
        return False
    return True


def hierarchy(mg: "Multigrid | None", system, matrix, refresh_every: int, positions: wp.array) -> "Multigrid":
    """The multigrid of ``matrix`` (just filled at the step's state, whose particle ``positions`` they
    are): ``mg`` if it was built for the same matrix and nails, refreshed every ``refresh_every``
    calls, else a new one."""
    key = (id(matrix), getattr(system, "_nail_version", 0), getattr(system, "_param_version", 0))
    if mg is None or mg.key != key or mg.matrix is not matrix:
        mg = Multigrid(matrix, system.free, positions, **OPTIONS)
        mg.key = key
        return mg
    mg.calls += 1
    if mg.calls % refresh_every == 0:
        mg.refresh(positions)
    else:  # the finest smoother follows the current matrix (the coarse levels keep their last refresh)
        mg.refresh_finest()
    return mg
