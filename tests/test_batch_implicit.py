"""pd.Batch with implicit Euler: a block-Jacobi PCG per world. Oracle: the same world built and run
alone on the solo fused implicit step (bit for bit), and the solo solve's own ConvergenceError."""

import os

import numpy as np
import pytest
import warp as wp
from test_batch import DEVICE, cloth, materials, solo

import particledyn as pd

W = 3
DT = 5e-3


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_world_equals_the_solo_implicit_run(precision):
    b = pd.Batch(cloth(), W, materials(), device=DEVICE, precision=precision)
    b.run("implicit-euler", DT, 70)  # a 64-step graph (the CG loop a while node), then single steps
    b.run("implicit-euler", DT, 5)
    assert b.blown_up().size == 0
    assert (b.step_counts() == 75).all()
    for i in range(W):
        s = solo(b, i, "implicit-euler", DT, (70, 5), precision)
        np.testing.assert_array_equal(b.positions(i), s.positions())
        np.testing.assert_array_equal(b.velocities(i), s.velocities())
        assert b.times()[i] == s.time
    # each world converged on its own: stiffer worlds took more iterations
    its = b.iterations()
    assert its[0] < its[1] < its[2]
    assert not np.array_equal(b.positions(0), b.positions(1))


def test_a_step_size_per_world_equals_the_solo_runs():
    m = {"dt": np.array([2e-3, 5e-3, 1e-2]), "stiffness_scale": np.array([1.0, 2.0, 0.5])}
    b = pd.Batch(cloth(plane=False), W, m, device=DEVICE)
    b.run(pd.ImplicitEuler(preconditioner="jacobi"), None, 10)
    for i in range(W):
        s = solo(b, i, "implicit-euler", None, (10,))
        np.testing.assert_array_equal(b.positions(i), s.positions())
        assert b.times()[i] == s.time


def test_a_world_that_does_not_converge_is_reported_and_the_others_go_on():
    m = {"stiffness_scale": np.array([1.0, 3.0, 1.0])}  # world 1 needs more than 10 iterations at its step 15
    b = pd.Batch(cloth(), W, m, device=DEVICE)
    b.run(pd.ImplicitEuler(max_iter=10), DT, 20)
    assert b.blown_up().tolist() == [1]
    err = b.failure(1)
    assert isinstance(err, pd.ConvergenceError)
    for i in range(W):
        built, _ = b.world_builder(i)
        s = built.build(device=DEVICE)
        s.check_stability = False
        if i == 1:  # alone, its solve fails at the same step, leaving the same last good state
            with pytest.raises(pd.ConvergenceError) as alone:
                s.run(pd.ImplicitEuler(max_iter=10), DT, 20)
            assert (err.step, err.iterations) == (alone.value.step, alone.value.iterations)
            assert err.residual == pytest.approx(alone.value.residual, rel=1e-6)
            assert err.particle == alone.value.particle
            assert b.step_counts()[1] == s.step_count == err.step
        else:
            s.run(pd.ImplicitEuler(max_iter=10), DT, 20)
        np.testing.assert_array_equal(b.positions(i), s.positions())
        np.testing.assert_array_equal(b.velocities(i), s.velocities())
    # a reset brings the world back, and it runs again (to the same failure)
    # in two shards ([0, 1], [2]) world 2 is the second shard's world 0: reported under its batch index
    last = {"stiffness_scale": np.array([1.0, 1.0, 3.0])}
    one, two = (pd.Batch(cloth(), W, last, device=DEVICE, devices=d) for d in ([DEVICE], [DEVICE, DEVICE]))
    for batch in (one, two):
        batch.run(pd.ImplicitEuler(max_iter=10), DT, 20)
        assert batch.blown_up().tolist() == [2]
    assert str(two.failure(2)) == str(one.failure(2)) and str(one.failure(2)).startswith("world 2 at step 15 ")
    b.reset([1])
    assert b.blown_up().size == 0
    b.run(pd.ImplicitEuler(max_iter=10), DT, 20)
    assert b.blown_up().tolist() == [1]


def test_the_multigrid_preconditioner_is_not_batched():
    b = pd.Batch(cloth(), W, device=DEVICE)
    with pytest.raises(pd.SceneError, match="multigrid"):
        b.run(pd.ImplicitEuler(preconditioner="multigrid"), DT, 1)
    b.run(pd.ImplicitEuler(preconditioner="auto"), DT, 2)  # auto: block Jacobi
    assert (b.step_counts() == 2).all()


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_batched_implicit_kernels_compile_for_sm90(precision, monkeypatch, tmp_path):
    """The GPU's batched implicit kernels (ELL Jacobian walks, tile reductions per world, varied rows,
    per-world mass and dt) compile with NVRTC (the oracle), before any is launched."""
    from particledyn import batch as batch_module
    from particledyn.batch_implicit import compose_batch_jacobians
    from particledyn.kernels import batch as bk
    from particledyn.kernels.batch_implicit import make_batch_implicit_kernels
    from particledyn.kernels.solvers import cg

    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    vary = batch_module.parse_vary({**materials(2), "dt": [1e-3, 2e-3]}, 2, cloth())
    shard = batch_module.Shard(cloth(), vary, 2, precision=precision)
    ev = bk.BatchEvaluation(shard.comp, shard.precision, cpu=False, vary_mass=True, vary_dt=True)
    jac = compose_batch_jacobians(shard)
    made = make_batch_implicit_kernels(ev, jac, cg.make_pcg_kernels(shard.precision, cpu=False))
    failures = []
    for name, k in made.items():
        if name == "scatter":  # (the CPU's pass)
            continue
        try:
            wp.compile_aot_module(k.module, arch=90, module_dir=tmp_path / k.key, use_ptx=True)
        except Exception as e:  # noqa: BLE001 (every kernel's error is reported)
            failures.append(f"{k.key}: {type(e).__name__}: {e}")
    assert not failures, "\n".join(failures)
