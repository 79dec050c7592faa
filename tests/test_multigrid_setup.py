"""The multigrid's set-up and its matrix-free finest level (particledyn/solvers/multigrid.py): the
tentative prolongator equals PyAMG's fit_candidates on the same aggregates, the device's Galerkin
operators equal scipy's P^T A P of the device's own prolongators, the smoother weights follow a
host power iteration, and the V-cycle with the matrix-free finest level equals the assembled one."""

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
import warp as wp

from particledyn.scenes import get_scene
from particledyn.solvers import multigrid as mgmod
from particledyn.solvers.implicit import ImplicitEuler
from particledyn.solvers.multigrid import Multigrid

pyamg = pytest.importorskip("pyamg")


def _cloth(size, precision="float64"):
    return get_scene("hanging-cloth").builder(size=size).build(device="cpu", precision=precision)


def _hierarchy(size=24, sweeps=1):
    system = _cloth(size)
    state = system.get_state()
    h = 200.0 / system.omega_max()
    matrix = system.system_matrix(state, -h * h, -h)
    return system, state, h, matrix, Multigrid(matrix, system.free, system.views(state)[0], max_coarse=16,
                                               sweeps=sweeps)


def _scipy(m):
    """A warp.sparse BSR matrix (blocks of any shape) as a scipy BSR matrix (float64)."""
    k = m.nnz
    values = m.values.numpy()[:k].astype(np.float64)
    r, c = values.shape[1:]
    return scipy.sparse.bsr_matrix((values, m.columns.numpy()[:k], m.offsets.numpy()[: m.nrow + 1]),
                                   shape=(r * m.nrow, c * m.ncol))


def test_tentative_prolongator_is_pyamgs_fit_candidates():
    rng = np.random.default_rng(1)
    n, nc = 40, 7
    aggregate = rng.integers(-1, nc, n).astype(np.int32)
    aggregate[:nc] = np.arange(nc)  # every aggregate non-empty
    candidates = rng.uniform(0.5, 2.0, n)
    T, coarse = mgmod._tentative(aggregate, candidates, nc, None)
    inside = aggregate >= 0
    agg = scipy.sparse.csr_array((np.ones(inside.sum()), (np.flatnonzero(inside), aggregate[inside])),
                                 shape=(n, nc))
    B = np.zeros((3 * n, 3))
    for c in range(3):
        B[c::3, c] = candidates
    Q, R = pyamg.aggregation.fit_candidates(agg, B)  # node aggregates, 3 candidates a node
    Tq = T.toarray()
    Qd = Q.toarray()
    # the same column space per aggregate and the same scaling up to each column's sign
    assert np.allclose(np.abs(Tq), np.abs(Qd), atol=1e-12)
    assert np.allclose(Tq.T @ Tq, np.diag(np.repeat((np.bincount(aggregate[inside], minlength=nc) > 0), 3)),
                       atol=1e-12)
    assert np.allclose(np.abs(np.diagonal(R.reshape(nc, 3, 3), axis1=1, axis2=2)), coarse[:, None], atol=1e-12)


def test_galerkin_operators_are_ptap_of_the_prolongators():
    _, _, _, matrix, mg = _hierarchy()
    assert len(mg.levels) >= 3
    A = matrix.to_scipy()
    for l, level in enumerate(mg.levels[:-1]):
        P = _scipy(level.P)
        coarse = _scipy(mg.levels[l + 1].A)
        ref = (P.T @ A @ P).toarray()
        assert np.allclose(coarse.toarray(), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        # P = (I - W A) T: W the level's weighted inverse diagonal
        T = level.prolongator.t
        Tm = scipy.sparse.bsr_matrix((T[2].numpy().astype(np.float64), T[1].numpy(), T[0].numpy()),
                                     shape=P.shape).toarray()
        W = scipy.sparse.block_diag(list(level.winv.numpy())).toarray()
        assert np.allclose(P.toarray(), Tm - W @ A.toarray() @ Tm, atol=1e-12 * np.abs(Tm).max())
        A = coarse


def test_rigid_tentative_spans_each_aggregates_rigid_body_modes():
    """T_l's columns of an aggregate span the rigid-body modes (translations, rotations about any point)
    of the aggregate's nodes at the current positions: PyAMG's fit_candidates of those modes spans the
    same space; at the coarse levels, the coarse image of the finest level's rigid-body modes."""
    system, state, h, matrix, mg = _hierarchy()
    x = system.views(state)[0].numpy().astype(np.float64)
    x = x + 0.05 * np.sin(7.0 * x[:, [2, 0, 1]])  # a curved cloth: the modes follow the current positions
    mg.refresh(wp.array(x, dtype=wp.vec3d, device="cpu"))
    n = len(x)
    r = x - np.array([0.3, -0.2, 0.1])
    rigid = np.zeros((n, 3, 6))  # u = t + theta x r, the 6 modes' displacements
    rigid[:, :, :3] = np.eye(3)
    rigid[:, 0, 4], rigid[:, 0, 5] = r[:, 2], -r[:, 1]
    rigid[:, 1, 3], rigid[:, 1, 5] = -r[:, 2], r[:, 0]
    rigid[:, 2, 3], rigid[:, 2, 4] = r[:, 1], -r[:, 0]
    B = rigid.reshape(3 * n, 6)
    prolong = np.eye(3 * n)
    for l, level in enumerate(mg.levels[:-1]):
        T = level.prolongator.t
        Tm = scipy.sparse.bsr_matrix((T[2].numpy().astype(np.float64), T[1].numpy(), T[0].numpy()),
                                     shape=(level.bs * level.n, 6 * mg.levels[l + 1].n)).toarray()
        prolong = prolong @ Tm  # the finest nodes' displacements of level l + 1's unknowns
        members = np.flatnonzero(np.abs(prolong).sum(axis=1) > 0)
        # the finest level's rigid-body modes are in the range of the tentative prolongators so far
        coef, *_ = np.linalg.lstsq(prolong[members], B[members], rcond=None)
        assert np.allclose(prolong[members] @ coef, B[members], atol=1e-10), l
        if l == 0:  # per aggregate, the same span as PyAMG's fit_candidates of the modes
            aggregate = np.full(n, -1)
            rows, cols = np.nonzero(np.abs(Tm[:, ::6][::3]) > 0)
            aggregate[rows] = cols
            inside = aggregate >= 0
            agg = scipy.sparse.csr_array((np.ones(inside.sum()), (np.flatnonzero(inside), aggregate[inside])),
                                         shape=(n, mg.levels[1].n))
            Q, _ = pyamg.aggregation.fit_candidates(agg, B)
            Q = Q.toarray()
            for a in range(mg.levels[1].n):
                dofs = np.flatnonzero(np.repeat(aggregate == a, 3))
                mine, theirs = Tm[dofs][:, 6 * a: 6 * a + 6], Q[dofs][:, 6 * a: 6 * a + 6]
                rank = np.linalg.matrix_rank(np.hstack([mine, theirs]), tol=1e-9)
                assert rank == np.linalg.matrix_rank(mine, tol=1e-9) == np.linalg.matrix_rank(theirs, tol=1e-9), a


def test_smoother_weights_follow_a_host_power_iteration():
    _, _, _, matrix, mg = _hierarchy()
    A = scipy.sparse.csr_matrix(matrix.to_scipy())
    n = A.shape[0] // 3
    blocks = np.zeros((n, 3, 3))
    for i in range(n):
        blk = A[3 * i: 3 * i + 3, 3 * i: 3 * i + 3].toarray()
        blocks[i] = np.linalg.inv(blk) if np.linalg.det(blk) != 0 else 0.0
    D = scipy.sparse.block_diag(blocks, format="csr")
    # the spectral radius of D^-1 A by ARPACK's Arnoldi iteration to rounding (not a power iteration)
    rho = np.max(np.abs(scipy.sparse.linalg.eigs(D @ A, k=1, which="LM", tol=0, return_eigenvectors=False)))
    w = mg.levels[0].omega
    # 20 power iterations land below rho, the 5% margin above: w = (4/3) / (1.05 lambda)
    assert 4.0 / 3.0 / (1.05 * rho) <= w * (1 + 1e-9) and w <= 4.0 / 3.0 / (0.8 * rho)


@pytest.mark.parametrize("sweeps", [1, 2])  # (2: the finest level's Chebyshev sweeps, their factors)
def test_matrix_free_finest_level_gives_the_assembled_vcycle(sweeps):
    system, state, h, _, mg = _hierarchy(sweeps=sweeps)
    fine = ImplicitEuler()._fine_level(system, "matrix-free")
    assert fine is not None
    fine.bind(state, -h * h, -h)
    n = system.particle_count
    free = system.free.numpy()[:, None]
    rng = np.random.default_rng(4)

    def B(r, with_fine):
        mg.fine = fine if with_fine else None
        z = wp.zeros(n, dtype=wp.vec3d, device="cpu")
        mg.apply(wp.array(r, dtype=wp.vec3d, device="cpu"), z)
        return z.numpy()

    for _ in range(3):
        u, v = rng.standard_normal((2, n, 3)) * free
        a, b = B(u, True), B(u, False)
        assert np.allclose(a, b, rtol=0, atol=1e-11 * np.abs(b).max())
        bv = B(v, True)
        assert abs(np.vdot(u, bv) - np.vdot(a, v)) <= 1e-12 * np.linalg.norm(u) * np.linalg.norm(bv)
        assert np.all(a[free[:, 0] == 0.0] == 0.0)


def test_device_loop_gives_the_host_loops_bits(monkeypatch):
    from particledyn.solvers.cg import conditional_graphs

    if not conditional_graphs("cpu"):
        pytest.skip("this Warp has no while graphs on the CPU")
    # the CPU graph loop runs the translations' hierarchy (the rigid-body modes' runs the host loop there)
    monkeypatch.setitem(mgmod.OPTIONS, "near_null", "translations")
    a, b = _cloth(24, "float32"), _cloth(24, "float32")
    h = 200.0 / a.omega_max()
    graph, host = ImplicitEuler(preconditioner="multigrid"), ImplicitEuler(preconditioner="multigrid")
    host.graph_loop = False
    iterations = []
    for _ in range(3):
        graph.step(a, h)
        host.step(b, h)
        iterations.append((graph.last_iterations, host.last_iterations))
    assert all(g == k and g > 3 for g, k in iterations), iterations
    assert graph._work[2]._graphs and not host._work[2]._graphs  # the first loop captured, the second not
    assert np.array_equal(a.positions(), b.positions()) and np.array_equal(a.velocities(), b.velocities())
    assert not np.array_equal(a.positions(), _cloth(24, "float32").positions())


def test_galerkin_kernels_by_block_and_by_row_give_the_same_bits():
    """The GPU's one-thread-a-block products and the CPU's one-thread-a-row products sum each block's
    terms in the same order: the same bits at every level (float32, the rigid-body modes' 3x6 and 6x6
    blocks)."""
    from particledyn.kernels.solvers import multigrid as K

    system = _cloth(24, "float32")
    state = system.get_state()
    h = 200.0 / system.omega_max()
    mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0], max_coarse=16)
    assert len(mg.levels) >= 3
    for level in mg.levels[:-1]:
        gal, pro, A = level.galerkin, level.prolongator, level.A_ref  # (the refresh reads A_ref)
        c, m = gal.coarse, pro.matrix
        gal.launches(A.values, mg._run)  # by row on the CPU
        by_row = gal.ap_values.numpy().copy(), c.values.numpy().copy()
        gal.ap_values.zero_()
        c.values.zero_()
        mgmod.typed_launch(K.sparse_product_blocks, len(gal.ap_values), inputs=[gal.ap_rows, gal.ap[1], *gal.a, m.offsets,
                                                                                m.columns, A.values, m.values],
                           outputs=[gal.ap_values], device="cpu")
        mgmod.typed_launch(K.sparse_transposed_product_blocks, len(gal.c_rows),
                           inputs=[gal.c_rows, c.columns, *pro.transpose, *gal.ap, m.values, gal.ap_values],
                           outputs=[c.values], device="cpu")
        assert np.array_equal(by_row[0], gal.ap_values.numpy()) and np.array_equal(by_row[1], c.values.numpy())
        assert np.abs(by_row[1]).max() > 0.0
