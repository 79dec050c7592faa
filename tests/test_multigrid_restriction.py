"""The multigrid's restriction x = P^T r (particledyn/solvers/multigrid.py): the CPU's one-thread scatter over P's
rows (kernel scattered_transposed_product) against the GPU's gather over P's transposed pattern (kernel
transposed_product, run here on the CPU), bit for bit, and both against SciPy's P^T r in float64."""

import numpy as np
import pytest
import scipy.sparse as sp
import warp as wp

from particledyn.kernels.modules import typed_launch
from particledyn.kernels.solvers import multigrid as kernels
from particledyn.scenes import get_scene
from particledyn.solvers.multigrid import Multigrid

pytest.importorskip("pyamg")


def _scipy(P):
    """P as a SciPy BSR matrix (float64)."""
    values = P.values.numpy().astype(np.float64)
    return sp.bsr_matrix((values, P.columns.numpy()[: len(values)], P.offsets.numpy()),
                         shape=(P.nrow * values.shape[1], P.ncol * values.shape[2]))


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("near_null", ["rigid", "translations"])
def test_the_scatter_restriction_gives_the_gathers_bits(precision, near_null):
    system = get_scene("hanging-cloth").builder(size=24).build(device="cpu", precision=precision)
    h = 200.0 / system.omega_max()
    state = system.get_state()
    mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0], max_coarse=16,
                   near_null=near_null)
    assert len(mg.levels) >= 3
    rng = np.random.default_rng(7)
    for level, nxt in zip(mg.levels[:-1], mg.levels[1:]):
        P, pro = level.P_cycle, level.prolongator
        r_np = rng.standard_normal((level.n, level.bs))
        r = wp.array(r_np, dtype=wp.types.vector(level.bs, level.precision.scalar), device="cpu")
        gathered = wp.zeros(pro.nc, dtype=wp.types.vector(nxt.bs, level.precision.scalar), device="cpu")
        scattered = wp.zeros_like(gathered)
        scattered.fill_(1.0)  # (the kernel zeroes its output first)
        typed_launch(kernels.transposed_product, pro.nc, [*pro.transpose, level.restrict_values, r], [gathered],
                     device="cpu")
        typed_launch(kernels.scattered_transposed_product, 1,
                     [level.n, pro.nc, P.offsets, P.columns, level.restrict_values, r], [scattered], device="cpu")
        assert np.array_equal(scattered.numpy(), gathered.numpy())
        expected = (_scipy(P).T @ r.numpy().astype(np.float64).reshape(-1)).reshape(pro.nc, nxt.bs)
        tol = 1e-4 if precision == "float32" else 1e-12
        assert np.allclose(scattered.numpy(), expected, rtol=0, atol=tol * np.abs(expected).max())
