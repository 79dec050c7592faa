"""The multigrid's refresh in float64 below a float32 system (``coarse_precision``): its Galerkin
operators are P^T A P to float64 rounding, its V-cycles stay symmetric positive definite, and on a
stiff float32 cloth with the rigid-body modes it takes the float64 solve's CG iterations where the
float32 products did not."""

import numpy as np
import pytest
import scipy.sparse
import warp as wp

import particledyn as pd
from particledyn.scenes import get_scene
from particledyn.solvers import multigrid as mgmod
from particledyn.solvers.multigrid import Multigrid


def _cloth(size, precision="float32"):
    return get_scene("hanging-cloth").builder(size=size).build(device="cpu", precision=precision)


def _bsr_scipy(A, bs_row, bs_col, ncol):
    n = A.nrow
    off, col = A.offsets.numpy()[: n + 1], A.columns.numpy()[: A.nnz]
    val = A.values.numpy()[: A.nnz].astype(np.float64)
    return scipy.sparse.bsr_matrix((val, col, off), shape=(n * bs_row, ncol * bs_col)).tocsr()


def _hierarchy(coarse_precision, size=24):
    system = _cloth(size)
    state = system.get_state()
    h = 200.0 / system.omega_max()
    mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0], max_coarse=16,
                   near_null="rigid", coarse_precision=coarse_precision)
    return system, mg


def test_float64_products_are_the_galerkin_operators_to_float64_rounding():
    _, mg = _hierarchy("products")
    assert [level.precision.name for level in mg.levels] == ["float32"] * len(mg.levels)
    for l, level in enumerate(mg.levels[:-1]):
        nxt = mg.levels[l + 1]
        A = _bsr_scipy(level.A_ref, level.bs, level.bs, level.n)
        P = _bsr_scipy(level.P, level.bs, nxt.bs, nxt.n)
        Ac = (P.T @ A @ P).toarray()
        got = _bsr_scipy(nxt.A_ref, nxt.bs, nxt.bs, nxt.n).toarray()
        assert np.abs(got - Ac).max() <= 1e-12 * np.abs(Ac).max(), l
        # the V-cycle's operator is the float32 rounding of the float64 one, and P's copy likewise
        cycle = _bsr_scipy(nxt.A, nxt.bs, nxt.bs, nxt.n).toarray()
        assert np.array_equal(cycle, got.astype(np.float32).astype(np.float64))
        assert np.array_equal(level.P_cycle.values.numpy(), level.P.values.numpy().astype(np.float32))
    # level 0's float64 copy is its float32 blocks exactly
    level0 = mg.levels[0]
    assert np.array_equal(level0.A_ref.values.numpy(), level0.A.values.numpy().astype(np.float64))


@pytest.mark.parametrize("coarse_precision", ["products", "float64"])
def test_mixed_precision_vcycles_are_symmetric_positive_definite(coarse_precision):
    system, mg = _hierarchy(coarse_precision)
    expect = ["float32"] + ["float64" if coarse_precision == "float64" else "float32"] * (len(mg.levels) - 1)
    assert [level.precision.name for level in mg.levels] == expect
    n = system.particle_count
    free = system.free.numpy()[:, None]
    rng = np.random.default_rng(5)

    def B(r):
        z = wp.zeros(n, dtype=wp.vec3f, device="cpu")
        mg.apply(wp.array(r.astype(np.float32), dtype=wp.vec3f, device="cpu"), z)
        return z.numpy().astype(np.float64)

    for _ in range(3):
        u, v = (rng.standard_normal((2, n, 3)) * free).astype(np.float32).astype(np.float64)
        bu, bv = B(u), B(v)
        # symmetric to float32 rounding (the finest level's work is float32)
        assert abs(np.vdot(u, bv) - np.vdot(bu, v)) <= 1e-5 * np.sqrt(np.vdot(u, bu) * np.vdot(v, bv))
        assert np.vdot(u, bu) > 0.0 and np.vdot(v, bv) > 0.0
        assert np.all(bv[free[:, 0] == 0.0] == 0.0)


def _iterations(precision, coarse_precision, monkeypatch, steps=6, max_sweeps=2):
    monkeypatch.setitem(mgmod.OPTIONS, "coarse_precision", coarse_precision)
    monkeypatch.setitem(mgmod.OPTIONS, "max_sweeps", max_sweeps)
    monkeypatch.setitem(mgmod.OPTIONS, "near_null", "rigid")
    system = _cloth(64, precision)
    solver = pd.ImplicitEuler(preconditioner="multigrid")
    h = 1000.0 / system.omega_max()
    got = []
    for _ in range(steps):
        system.run(solver, h, 1)
        got.append(solver.last_iterations)
    return got


@pytest.mark.parametrize("max_sweeps", [2, 8])
def test_float64_products_take_the_float64_solves_iterations(monkeypatch, max_sweeps):
    # (with float32 products the 6th step took 32 iterations at max_sweeps=2 and did not converge in
    # 300, relative residual 4.9e-6, at max_sweeps=8: the float32 stall, reproduced on the CPU)
    reference = _iterations("float64", "same", monkeypatch, max_sweeps=max_sweeps)
    mixed = _iterations("float32", "products", monkeypatch, max_sweeps=max_sweeps)
    # (the first step starts from rest: float64 converges at once where float32 needs a few)
    assert all(abs(a - b) <= 1 for a, b in zip(mixed[1:], reference[1:])), (mixed, reference)
    assert max(mixed) <= max(reference) + 1, (mixed, reference)


def test_auto_refreshes_the_rigid_modes_in_float64_below_float32():
    from particledyn.precision import resolve_precision

    f32, f64 = resolve_precision("float32"), resolve_precision("float64")
    assert mgmod.auto_coarse_precision(True, f32) == "products"
    assert mgmod.auto_coarse_precision(False, f32) == "same"
    assert mgmod.auto_coarse_precision(True, f64) == "same"
    _, mg = _hierarchy("auto", size=16)
    assert mg.rigid and mg.refresh_precision.name == "float64" and mg.coarse_precision.name == "float32"
