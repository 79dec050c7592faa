"""A smoothed-aggregation algebraic multigrid preconditioner for the implicit solve (kernels in
kernels/solvers/multigrid.py): a symmetric V-cycle over the assembled system matrix
(particledyn/assembly.py), for any spring network.

Set-up, once per topology (the forces' couplings and the nails): PyAMG's smoothed aggregation
(Vanek, Mandel and Brezina 1996; for cloth, Tamstorf, Jones and McCormick 2015) gives, on the host,
from the assembled matrix at the current state, the aggregation and the tentative prolongators T_l
(3x3 blocks: the near-null space is the three translations, so every level keeps vec3 unknowns),
which stay fixed. Each :meth:`Multigrid.refresh` then recomputes on the device, level by level, the
weighted block-Jacobi inverse W_l = w_l D_l^-1, the smoothed prolongator P_l = (I - W_l A_l) T_l and
the Galerkin operator A_(l+1) = P_l^T A_l P_l (gathers over term lists planned once with NumPy: each
block sums its terms in a fixed order, no float atomics), and the coarsest level's dense inverse
(host: that level has at most ``max_coarse`` blocks). The implicit solver refreshes every
``refresh_every`` steps.

A V-cycle (:meth:`Multigrid.apply`): weighted block Jacobi before and after the coarse correction,
the same sweeps both sides, the coarsest level solved exactly, the nails' filter on the result, so
the preconditioner B is symmetric and positive definite on the free subspace and CG stays CG.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp
import warp.sparse as sparse

from ..kernels.solvers import multigrid as kernels

__all__ = ["Multigrid"]


#: The prolongator smoother's weight over the local (Gershgorin) bound of rho(D^-1 A) (PyAMG's "local"
#: weighting: no eigenvalue estimate, which took most of the set-up).
PROLONGATOR_OMEGA = 1.8


class _Level:
    """One level: its operator (BSR of 3x3 blocks), the weighted inverse diagonal W = w D^-1, the
    prolongator from the next level (and its plans), and the level's vectors."""

    def __init__(self, A, n, precision, device):
        self.A, self.n = A, n
        self.winv = wp.zeros(n, dtype=precision.mat33, device=device)
        self.b = wp.zeros(n, dtype=precision.vec3, device=device)
        self.x = wp.zeros(n, dtype=precision.vec3, device=device)
        self.y = wp.zeros(n, dtype=precision.vec3, device=device)
        self.r = wp.zeros(n, dtype=precision.vec3, device=device)
        self.e = wp.zeros(n, dtype=precision.vec3, device=device)
        self.P = self.galerkin = self.prolongator = None
        self.omega = 1.0


def _expand(rows_or_cols: np.ndarray, indptr: np.ndarray):
    """For each entry e (with index key rows_or_cols[e] into a CSR row pointer ``indptr``), each position
    of that row: (entry of each term, position of each term), vectorized."""
    count = indptr[rows_or_cols + 1] - indptr[rows_or_cols]
    entry = np.repeat(np.arange(len(rows_or_cols)), count)
    start = np.repeat(np.cumsum(count) - count, count)
    position = np.repeat(indptr[rows_or_cols], count) + (np.arange(int(count.sum())) - start)
    return entry, position


def _grouped(keys: np.ndarray):
    """(distinct keys sorted, CSR offsets of each key's terms, the order that groups the terms stably)."""
    order = np.argsort(keys, kind="stable")
    distinct, counts = np.unique(keys[order], return_counts=True)
    offsets = np.zeros(len(distinct) + 1, dtype=np.int32)
    np.cumsum(counts, out=offsets[1:])
    return distinct, offsets, order


class _Galerkin:
    """The plan of A_c = P^T A P for a fixed pattern of A (BSR offsets, columns) and a fixed P (scipy BSR
    of 3x3 blocks, sorted): each block of A P and of P^T (A P) as a list of terms, built once with
    NumPy; :meth:`apply` runs the two gathers (kernels galerkin_ap, galerkin_ptap)."""

    def __init__(self, a_offsets, a_columns, p_ptr, p_cols, nc, p_values, precision, device):
        n = len(p_ptr) - 1
        a_rows = np.repeat(np.arange(n), np.diff(a_offsets))
        p_ptr, p_cols = p_ptr.astype(np.int64), p_cols.astype(np.int64)
        ka, kp = _expand(a_columns.astype(np.int64), p_ptr)              # A[i, j] P[j, J] -> (A P)[i, J]
        ap_keys, ap_offsets, order = _grouped(a_rows[ka] * nc + p_cols[kp])
        dev = device
        ints = lambda a: wp.array(np.ascontiguousarray(a).astype(np.int32), dtype=wp.int32, device=dev)  # noqa: E731
        self.ap = (ints(ap_offsets), ints(ka[order]), ints(kp[order]))
        ap_rows = ap_keys // nc
        kq, kp2 = _expand(ap_rows, p_ptr)                                # P[i, I]^T (A P)[i, J] -> A_c[I, J]
        c_keys, c_offsets, order2 = _grouped(p_cols[kp2] * nc + (ap_keys // 1 % nc)[kq])
        self.ptap = (ints(c_offsets), ints(kp2[order2]), ints(kq[order2]))
        self.p_values = p_values
        self.ap_values = wp.zeros(len(ap_keys), dtype=precision.mat33, device=dev)
        rows, cols = c_keys // nc, c_keys % nc
        self.coarse = sparse.bsr_from_triplets(nc, nc, ints(rows), ints(cols),
                                               wp.zeros(len(c_keys), dtype=precision.mat33, device=dev),
                                               prune_numerical_zeros=False)
        if not np.array_equal(self.coarse.columns.numpy()[: len(c_keys)], cols):
            raise RuntimeError("warp.sparse ordered the coarse operator's blocks unexpectedly")
        self.terms = len(ka) + len(kq)

    def apply(self, a_values: wp.array) -> None:
        """coarse.values = P^T A P for A's current values."""
        dev = self.p_values.device
        wp.launch(kernels.galerkin_ap, dim=self.ap_values.shape[0], inputs=[*self.ap, self.p_values, a_values],
                  outputs=[self.ap_values], device=dev)
        wp.launch(kernels.galerkin_ptap, dim=self.coarse.nnz, inputs=[*self.ptap, self.p_values, self.ap_values],
                  outputs=[self.coarse.values], device=dev)


class _Prolongator:
    """P = (I - W A) T on the fixed pattern of A T (T: the tentative prolongator, fixed; W = w D^-1 of
    the level), recomputed on the device at each refresh (kernel smooth_prolongator), and the plan
    of its transpose for the restriction (kernel transposed_product)."""

    def __init__(self, a_offsets, a_columns, T, precision, device):
        n, nc = T.shape[0] // 3, T.shape[1] // 3
        ints = lambda a: wp.array(np.ascontiguousarray(a).astype(np.int32), dtype=wp.int32, device=device)  # noqa: E731
        a_rows = np.repeat(np.arange(n), np.diff(a_offsets))
        t_ptr, t_cols = T.indptr.astype(np.int64), T.indices.astype(np.int64)
        ka, kt = _expand(a_columns.astype(np.int64), t_ptr)              # A[i, j] T[j, J] -> P[i, J]
        keys, offsets, order = _grouped(a_rows[ka] * nc + t_cols[kt])
        t_keys = np.repeat(np.arange(n), np.diff(t_ptr)) * nc + t_cols
        at = np.searchsorted(keys, t_keys)
        if not np.array_equal(keys[np.minimum(at, len(keys) - 1)], t_keys):
            raise RuntimeError("the tentative prolongator's pattern is not inside A T's")
        t_at = np.full(len(keys), -1, dtype=np.int64)
        t_at[at] = np.arange(len(t_keys))
        rows, cols = keys // nc, keys % nc
        self.rows_np, self.cols_np, self.nc = rows, cols, nc
        self.ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=self.ptr[1:])
        self.plan = (ints(offsets), ints(ka[order]), ints(kt[order]),
                     wp.array(T.data.astype(precision.np_dtype), dtype=precision.mat33, device=device), ints(t_at),
                     ints(rows))
        self.matrix = sparse.bsr_from_triplets(n, nc, ints(rows), ints(cols),
                                               wp.zeros(len(keys), dtype=precision.mat33, device=device),
                                               prune_numerical_zeros=False)
        if not np.array_equal(self.matrix.columns.numpy()[: len(keys)], cols):
            raise RuntimeError("warp.sparse ordered the prolongator's blocks unexpectedly")
        by_col = np.argsort(cols, kind="stable")                         # the transpose: P's blocks by column
        t_offsets = np.zeros(nc + 1, dtype=np.int64)
        np.cumsum(np.bincount(cols, minlength=nc), out=t_offsets[1:])
        self.transpose = (ints(t_offsets), ints(rows[by_col]), ints(by_col))
        self.nnz = len(keys)

    def smooth(self, a_values: wp.array, winv: wp.array) -> None:
        """matrix.values = (I - W A) T for A's current values."""
        wp.launch(kernels.smooth_prolongator, dim=self.nnz, inputs=[*self.plan, a_values, winv],
                  outputs=[self.matrix.values], device=a_values.device)

    def restrict(self, y: wp.array, out: wp.array) -> None:
        """out = P^T y."""
        wp.launch(kernels.transposed_product, dim=self.nc, inputs=[*self.transpose, self.matrix.values, y],
                  outputs=[out], device=y.device)


def _rho_dinv_a(A, iterations: int = 20, seed: int = 0) -> float:
    """An estimate of the spectral radius of D^-1 A (D: A's 3x3 diagonal blocks) by power iteration on
    the host (float64), 5% above the last Rayleigh quotient."""
    import scipy.sparse

    A = A.tobsr(blocksize=(3, 3))
    n = A.shape[0] // 3
    blocks = np.zeros((n, 3, 3))
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    on = A.indices == rows
    blocks[rows[on]] = A.data[on]
    det = np.linalg.det(blocks)
    blocks[det == 0.0] = np.eye(3)
    dinv = scipy.sparse.block_diag(list(np.linalg.inv(blocks)), format="bsr") if n < 64 else \
        scipy.sparse.bsr_matrix((np.linalg.inv(blocks), np.arange(n), np.arange(n + 1)), shape=A.shape)
    x = np.random.default_rng(seed).standard_normal(A.shape[0])
    lam = 1.0
    for _ in range(iterations):
        y = dinv @ (A @ x)
        lam = float(np.linalg.norm(y) / max(np.linalg.norm(x), 1e-300))
        x = y / max(np.linalg.norm(y), 1e-300)
    return 1.05 * lam


class Multigrid:
    """The smoothed-aggregation hierarchy of one system matrix and its V-cycle.

    Args:
        matrix: The :class:`particledyn.assembly.SystemMatrix` (filled at the state the hierarchy is
            built from); level 0's operator is its ``matrix``, read in place at each refresh.
        free: The nails' filter S, shape [n] (the system's ``free``).
        sweeps: Weighted block-Jacobi sweeps before and after each coarse correction.
        max_coarse: Most blocks of the coarsest level (solved by its dense inverse).
        smoothing_weight: w / rho(D^-1 A) is the smoother's weight w at each level (4/3: the usual
            choice for Jacobi smoothing; rho estimated at set-up).
        coarse_sweep_growth: Each coarser level smooths this many times more (:meth:`level_sweeps`).
        strength: PyAMG's strength-of-connection threshold theta (couplings weaker than theta times
            the geometric mean of their diagonals do not join aggregates).

    Attributes:
        levels: The levels, finest first; ``levels[l].n`` blocks each.
        setup_seconds: Host time of the set-up (PyAMG and the uploads), and ``refresh_seconds`` of the
            last refresh.
    """

    def __init__(self, matrix, free: wp.array, *, sweeps: int = 1, max_coarse: int = 64,
                 smoothing_weight: float = 4.0 / 3.0, strength: float = 0.0, coarse_sweep_growth: int = 2):
        import pyamg

        t0 = time.perf_counter()
        A0 = matrix.matrix
        self.device = A0.values.device
        self.precision = _precision_of(A0)
        self.free, self.sweeps, self.weight = free, max(1, int(sweeps)), float(smoothing_weight)
        self.growth = max(1, int(coarse_sweep_growth))
        host = matrix.to_scipy().tocsr()
        n = host.shape[0] // 3
        B = np.zeros((3 * n, 3))
        for c in range(3):
            B[c::3, c] = 1.0
        ml = pyamg.smoothed_aggregation_solver(host, B=B, symmetry="symmetric",
                                               strength=("symmetric", {"theta": float(strength)}),
                                               aggregate="standard", smooth=("jacobi", {"omega": PROLONGATOR_OMEGA, "weighting": "local"}),
                                               presmoother=None, postsmoother=None, improve_candidates=None,
                                               max_levels=12, max_coarse=3 * int(max_coarse), keep=True)
        p, dev = self.precision, self.device
        self.levels = [_Level(A0, n, p, dev)]
        hosts = [host]
        for lv in ml.levels[:-1]:
            P = lv.P.tobsr(blocksize=(3, 3))  # (PyAMG's smoothed P: the set-up's rho estimates only)
            T = lv.T.tobsr(blocksize=(3, 3))
            T.sort_indices()
            level = self.levels[-1]
            A = level.A
            a_offsets, a_columns = A.offsets.numpy()[: level.n + 1], A.columns.numpy()[: A.nnz]
            level.prolongator = pro = _Prolongator(a_offsets, a_columns, T, p, dev)
            level.P = pro.matrix
            level.galerkin = _Galerkin(a_offsets, a_columns, pro.ptr, pro.cols_np, pro.nc, pro.matrix.values, p, dev)
            nc = P.shape[1] // 3
            self.levels.append(_Level(level.galerkin.coarse, nc, p, dev))
            hosts.append((P.T @ hosts[-1] @ P).tocsr())
        for level, h in zip(self.levels, hosts):
            level.omega = self.weight / _rho_dinv_a(h)
        coarse = self.levels[-1]
        nc = coarse.n
        rows, cols = np.divmod(np.arange(nc * nc), nc)
        coarse.inverse = sparse.bsr_from_triplets(
            nc, nc, wp.array(rows.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(cols.astype(np.int32), dtype=wp.int32, device=dev),
            wp.zeros(nc * nc, dtype=p.mat33, device=dev), prune_numerical_zeros=False)
        self.matrix, self.key, self.calls = matrix, None, 0
        self.refresh_seconds = 0.0
        self.refresh()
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
        s = self.precision.np_dtype().itemsize
        total = 0
        for l, level in enumerate(self.levels):
            if l > 0:
                total += level.A.nnz * (9 * s + 4) + 4 * (level.n + 1)
            if level.P is not None:  # P, and its transposed pattern (row and block index a block)
                total += level.P.nnz * (9 * s + 4 + 8) + 4 * (level.P.nrow + level.P.ncol + 2)
            total += level.n * (9 * s + 4 * 3 * s)
        nc = self.levels[-1].n
        return total + nc * nc * (9 * s + 4)

    def refresh(self) -> None:
        """Recomputes the coarse operators A_(l+1) = R_l A_l P_l from level 0's current values, every
        level's W = w D^-1 and the coarsest level's dense inverse (one host round trip, small)."""
        t0 = time.perf_counter()
        dev, s = self.device, self.precision.scalar
        for l, level in enumerate(self.levels):
            A = level.A
            wp.launch(kernels.weighted_inverse_diagonal, dim=level.n, inputs=[A.offsets, A.columns, A.values,
                                                                              s(level.omega)],
                      outputs=[level.winv], device=dev)
            if l < len(self.levels) - 1:  # P_l = (I - W_l A_l) T_l, then A_(l+1) = P_l^T A_l P_l
                level.prolongator.smooth(A.values, level.winv)
                level.galerkin.apply(A.values)
        coarse = self.levels[-1]
        nc, A = coarse.n, coarse.A
        dense = np.zeros((nc, 3, nc, 3))
        offsets, columns = A.offsets.numpy()[: nc + 1], A.columns.numpy()[: A.nnz]
        rows = np.repeat(np.arange(nc), np.diff(offsets))
        dense[rows, :, columns, :] = A.values.numpy()[: A.nnz].astype(np.float64)
        dense = dense.reshape(3 * nc, 3 * nc)
        # the inverse (an unknown that the level does not reach, an empty row: 0 there)
        empty = ~dense.any(axis=1)
        dense[empty, empty] = 1.0
        inv = np.linalg.inv(dense)
        inv[empty, :] = 0.0
        inv[:, empty] = 0.0
        inv = inv.reshape(nc, 3, nc, 3).transpose(0, 2, 1, 3)
        coarse.inverse.values.assign(inv.reshape(nc * nc, 3, 3).astype(self.precision.np_dtype))
        self.refresh_seconds = time.perf_counter() - t0

    def apply(self, r: wp.array, z: wp.array) -> None:
        """z = B r, one V-cycle (B symmetric positive definite on the free subspace; nailed rows 0)."""
        self._cycle(0, r, z)
        wp.launch(kernels.filter_vector, dim=self.levels[0].n, inputs=[self.free], outputs=[z], device=self.device)

    def level_sweeps(self, l: int) -> int:
        """Smoothing sweeps before (and after) the coarse correction at level l: ``sweeps`` times
        ``coarse_sweep_growth``^l, at most 8 (a coarse level is ~10x smaller: more sweeps cost little
        and make up for an aggressive coarsening)."""
        return int(min(8, self.sweeps * self.growth ** l))

    def _cycle(self, l: int, b: wp.array, out: wp.array) -> None:
        """out = level l's V-cycle of b (out is none of the level's own buffers x, y)."""
        dev, s = self.device, self.precision.scalar
        level = self.levels[l]
        n, A = level.n, level.A
        if l == len(self.levels) - 1:
            inv = level.inverse
            wp.launch(kernels.product, dim=n, inputs=[inv.offsets, inv.columns, inv.values, b, s(1.0), s(0.0)],
                      outputs=[out], device=dev)
            return
        csr = [A.offsets, A.columns, A.values, level.winv, b]
        # pre-smoothing: x = W b, then x += W (b - A x) (Jacobi sweeps between the buffers x and y)
        x, y = level.x, level.y
        sweeps = self.level_sweeps(l)
        wp.launch(kernels.smooth_from_zero, dim=n, inputs=[level.winv, b], outputs=[x], device=dev)
        for _ in range(sweeps - 1):
            wp.launch(kernels.smooth, dim=n, inputs=[*csr, x], outputs=[y], device=dev)
            x, y = y, x
        # coarse correction: x += P (next level's V-cycle of R (b - A x))
        nxt = self.levels[l + 1]
        wp.launch(kernels.residual, dim=n, inputs=[A.offsets, A.columns, A.values, b, x], outputs=[level.r],
                  device=dev)
        P = level.P
        level.prolongator.restrict(level.r, nxt.b)
        self._cycle(l + 1, nxt.b, nxt.e)
        wp.launch(kernels.product, dim=n, inputs=[P.offsets, P.columns, P.values, nxt.e, s(1.0), s(1.0)],
                  outputs=[x], device=dev)
        # post-smoothing, the same sweeps, the last one into out
        for k in range(sweeps):
            dst = out if k == sweeps - 1 else y
            wp.launch(kernels.smooth, dim=n, inputs=[*csr, x], outputs=[dst], device=dev)
            x, y = dst, x


def _precision_of(A):
    """The particledyn Precision of a BSR matrix's blocks."""
    from ..precision import resolve_precision

    return resolve_precision("float64" if A.scalar_type is wp.float64 else "float32")


#: The hierarchy's options (:class:`Multigrid`'s keyword arguments) that the implicit solvers use.
OPTIONS = {"sweeps": 1, "max_coarse": 16, "smoothing_weight": 4.0 / 3.0, "coarse_sweep_growth": 2}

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


def hierarchy(mg: "Multigrid | None", system, matrix, refresh_every: int) -> "Multigrid":
    """The multigrid of ``matrix`` (just filled at the step's state): ``mg`` if it was built for the same
    matrix and nails, refreshed every ``refresh_every`` calls, else a new one."""
    key = (id(matrix), getattr(system, "_nail_version", 0), getattr(system, "_param_version", 0))
    if mg is None or mg.key != key or mg.matrix is not matrix:
        mg = Multigrid(matrix, system.free, **OPTIONS)
        mg.key = key
        return mg
    mg.calls += 1
    if mg.calls % refresh_every == 0:
        mg.refresh()
    return mg
