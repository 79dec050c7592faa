"""The embedded pairs' step-size control kernels (kernels/solvers/embedded.py ``rk45_control``,
``dop853_control``, launched through ``particledyn.solvers.embedded.StepControl``) against SciPy's
controller written out in Python floats (the oracle), over many worlds at once; and their CUDA
compile (NVRTC) for every sums type a solver gives them."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels.solvers import embedded as ek
from particledyn.solvers.embedded import StepControl


def scipy_control(solver, err, h, hs, final, rejected):
    """SciPy's RungeKutta._step_impl controller: (accepted, next step size) in Python floats."""
    exponent = -1.0 / (solver.error_order + 1)
    if err < 1.0:
        factor = solver.max_factor if err == 0.0 else min(solver.max_factor, solver.safety * err**exponent)
        if rejected:
            factor = min(1.0, factor)
        return True, (max(hs * factor, h) if final else hs * factor)
    factor = solver.safety * err**exponent if math.isfinite(err) else solver.min_factor
    return False, hs * max(solver.min_factor, factor)


def attempts(worlds: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    h = 10.0 ** rng.uniform(-6, -2, worlds)
    hs = np.where(rng.random(worlds) < 0.3, h * rng.uniform(0.1, 1.0, worlds), h)
    final = rng.random(worlds) < 0.4
    rejected = rng.random(worlds) < 0.3
    going = rng.random(worlds) < 0.9
    return h, hs, final, rejected, going


@pytest.mark.parametrize("name", ["rk45", "dop853"])
def test_the_control_kernel_is_scipys_controller_per_world(name):
    solver = pd.make_solver(name)
    W, count = 64, 36
    rng = np.random.default_rng(1)
    # the sums: errors around 1 (accepted and rejected), 0, and not finite
    s = 10.0 ** rng.uniform(-4, 4, (W, 2)) * count
    s[0] = 0.0
    s[1, 0] = np.inf
    s[2, 0] = np.nan
    if name == "rk45":
        sums = wp.array(s[:, 0], dtype=wp.float64, device="cpu")
    else:
        sums = wp.array(s, dtype=wp.vec2d, device="cpu")
    h, hs, final, rejected, going = attempts(W)
    going[:3] = True
    control = StepControl(solver, "cpu", W)
    control.host_out[:] = -1.0  # rows not going stay as they were
    err, accepted, h1 = control(sums, count, h, hs, final, rejected, going)
    for w in range(W):
        if not going[w]:
            assert (err[w], accepted[w], h1[w]) == (-1.0, -1.0, -1.0)
            continue
        if name == "rk45":
            want = math.sqrt(s[w, 0] / count)
        else:
            s5, s3 = (float(v) for v in s[w])
            want = 0.0 if s5 == 0.0 and s3 == 0.0 else abs(float(hs[w])) * s5 / math.sqrt((s5 + 0.01 * s3) * count)
        np.testing.assert_allclose(err[w], want, rtol=4e-16)
        ok, h_next = scipy_control(solver, float(err[w]), float(h[w]), float(hs[w]), bool(final[w]),
                                   bool(rejected[w]))
        assert accepted[w] == float(ok), (w, err[w])
        np.testing.assert_allclose(h1[w], h_next, rtol=4e-16)
    assert {0.0, 1.0} <= set(accepted[going].tolist())
    assert accepted[0] == 1.0 and accepted[1] == 0.0 and accepted[2] == 0.0


@pytest.mark.parametrize("name", ["rk45", "dop853"])
def test_a_world_alone_and_in_a_batch_of_controls_gets_the_same_bits(name):
    # the solo solver's control (one world) and a batch's (a thread a world): the same kernel, the same bits
    solver = pd.make_solver(name)
    W, count = 8, 18
    rng = np.random.default_rng(2)
    s = 10.0 ** rng.uniform(-3, 3, (W, 2)) * count
    dtype = wp.float64 if name == "rk45" else wp.vec2d
    values = s[:, 0] if name == "rk45" else s
    h, hs, final, rejected, _ = attempts(W, 3)
    many = StepControl(solver, "cpu", W)(wp.array(values, dtype=dtype, device="cpu"), count, h, hs, final, rejected,
                                         1.0)
    one = StepControl(solver, "cpu", 1)
    for w in range(W):
        got = one(wp.array(values[w:w + 1], dtype=dtype, device="cpu"), count, h[w], hs[w], final[w], rejected[w], 1.0)
        assert [float(a[0]) for a in got] == [float(a[w]) for a in many]


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
def test_the_control_kernels_compile_for_sm90(tmp_path):
    # every sums type: RK45's scalar sums on a GPU (float32, float64), DOP853's vec2 (float32, float64)
    for kernel, dtype in ((ek.rk45_control, wp.float32), (ek.rk45_control, wp.float64),
                          (ek.dop853_control, wp.vec2f), (ek.dop853_control, wp.vec2d)):
        wp.overload(kernel, {"sums": wp.array(dtype=dtype)})
    wp.compile_aot_module(ek.rk45_control.module, arch=90, module_dir=tmp_path, use_ptx=True)
