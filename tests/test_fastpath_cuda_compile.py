"""Every fast-path CUDA kernel compiles for sm_90 (NVRTC), for both precisions.

Oracle: NVRTC itself. Compiles every fused solver kernel, the fused derivative and the GPU's
(gather) force terms of the every-force scene of ``test_fastpath_cuda.py``, so a CUDA-only
compile error shows before the kernels are first launched. Runs where a CUDA device is present; on
a machine without one set ``PD_CUDA_COMPILE=1`` to compile with Warp's NVRTC alone (no launch).
"""

from __future__ import annotations

import os

import pytest
import warp as wp
from test_fastpath_cuda import scene

import particledyn as pd
from particledyn.fused import compose
from particledyn.kernels import fused as sk
from particledyn.kernels.solvers import cg, embedded, explicit, implicit, symplectic
from particledyn.solvers.dop853 import pattern
from particledyn.solvers.explicit import _FusedRungeKutta
from particledyn.solvers.implicit import compose_jacobians

pytestmark = [pytest.mark.cuda,
              pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                                 reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")]


def cuda_kernels(precision: str) -> list:
    """The fast path's kernels of the every-force scene, generated for a GPU: the springs' ELL
    gathers and the angle springs' gather in place of the CPU's scatters."""
    system = scene(precision, "cpu")
    comp = compose(system)
    ev = sk.Evaluation(comp, system.precision, cpu=False)
    kernels = [sk.make_derivative_kernel(ev), symplectic.make_symplectic_euler_step(ev),
               *symplectic.make_verlet_steps(ev),
               *(explicit.make_rk_stage(ev, kind) for stages in (4, 2, 1)  # RK4's, midpoint's, Euler's stages
                 for kind in _FusedRungeKutta.stage_kinds(stages)),
               embedded.make_fused_stage(ev, embedded.Method(6)),
               embedded.make_fused_stage(ev, embedded.Method(12, pattern()))]
    jac = compose_jacobians(system)
    pcg = cg.make_pcg_kernels(system.precision, cpu=False)
    kernels += [implicit.make_implicit_prepare(ev, jac, pcg), implicit.make_implicit_product(ev, jac, pcg),
                implicit.make_implicit_finish(ev), pcg.init, pcg.update, pcg.alpha, pcg.beta, pcg.direction]
    return kernels


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_every_fast_path_kernel_compiles_for_sm90(precision, monkeypatch, tmp_path):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    monkeypatch.setitem(pd.AngleSprings.layouts, "cpu", "gather")
    failures = []
    for k in cuda_kernels(precision):
        try:
            wp.compile_aot_module(k.module, arch=90, module_dir=tmp_path / k.key, use_ptx=True)
        except Exception as e:  # noqa: BLE001 (every kernel's error is reported, not the first's)
            failures.append(f"{k.key}: {type(e).__name__}: {e}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_ell_walk_with_rest_lengths_per_slot_compiles_for_sm90(precision, monkeypatch, tmp_path):
    # a mesh cloth (more parameter classes than a packed slot holds): its force and Jacobian walks with
    # the rest lengths per slot, in the kernels that run them
    from test_fastpath import mesh_cloth

    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    system = mesh_cloth(precision)
    assert next(f for f in system.forces if isinstance(f, pd.Springs)).walk(system) == "ell-rest"
    ev = sk.Evaluation(compose(system), system.precision, cpu=False)
    jac, pcg = compose_jacobians(system), cg.make_pcg_kernels(system.precision, cpu=False)
    for k in (sk.make_derivative_kernel(ev), symplectic.make_symplectic_euler_step(ev),
              implicit.make_implicit_prepare(ev, jac, pcg), implicit.make_implicit_product(ev, jac, pcg)):
        wp.compile_aot_module(k.module, arch=90, module_dir=tmp_path / k.key, use_ptx=True)
