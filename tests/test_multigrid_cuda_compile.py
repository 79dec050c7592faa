"""Every multigrid kernel that a CUDA device runs compiles for sm_90 (NVRTC), for the hierarchies
the implicit solve builds: the rigid-body modes with the refresh in float64 ("products", the float32
default) and in float64 throughout the coarse levels, a warp a coarse row (``row_threads=32``, tiled
at block_dim 32), translations in float32; the GPU's one-thread-a-block Galerkin products too.

Oracle: NVRTC itself. Runs where a CUDA device is present; on a machine without one set
``PD_CUDA_COMPILE=1`` to compile with Warp's NVRTC alone (no launch).
"""

from __future__ import annotations

import os
import types

import numpy as np
import pytest
import warp as wp

from particledyn.kernels.modules import typed
from particledyn.kernels.solvers import multigrid as K
from particledyn.kernels.solvers import multigrid_rows
from particledyn.precision import resolve_precision
from particledyn.scenes import get_scene
from particledyn.solvers.multigrid import Multigrid

pytestmark = [pytest.mark.cuda,
              pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                                 reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")]

HIERARCHIES = [("products", 1, "rigid"), ("products", 32, "rigid"), ("float64", 1, "rigid"),
               ("same", 1, "translations")]


def _gpu_kernels() -> list:
    """(kernel, block_dim or None) of every launch of the V-cycle and the refresh, as a CUDA device
    launches them (the Galerkin products one thread a block), the hierarchies built on the CPU."""
    system = get_scene("hanging-cloth").builder(size=24).build(device="cpu", precision="float32")
    state = system.get_state()
    h = 200.0 / system.omega_max()
    got = {}

    def collect(kernel, dim, inputs, outputs, block_dim=None):
        if kernel is not None:
            args = [*inputs, *outputs]
            k = typed(kernel, args)
            if k.is_generic:  # (the overload a launch would add)
                k.add_overload(k.infer_argument_types(args))
            got[id(k)] = (k, block_dim)

    for coarse_precision, row_threads, near_null in HIERARCHIES:
        mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0], max_coarse=16,
                       coarse_precision=coarse_precision, row_threads=row_threads, near_null=near_null)
        z = wp.zeros(system.particle_count, dtype=wp.vec3f, device="cpu")
        mg._cycle(0, wp.array(np.ones((system.particle_count, 3), np.float32), dtype=wp.vec3f, device="cpu"), z,
                  collect)
        for level in mg.levels[:-1]:  # the GPU's branch of the Galerkin products
            values = level.A_ref.values
            proxy = types.SimpleNamespace(device=types.SimpleNamespace(is_cpu=False), dtype=values.dtype)
            gal = level.galerkin
            real = gal.launches.__func__
            real(gal, proxy, lambda k, d, i, o, **kw: collect(k, d, [values if a is proxy else a for a in i], o, **kw))
        mg._device_refresh(collect)
    for precision in ("float32", "float64"):
        for k in K.multigrid_cg_kernels(resolve_precision(precision), False):
            got[id(k)] = (k, None)
    return list(got.values())


def test_every_multigrid_kernel_compiles_for_sm90(tmp_path):
    failures, kernels = [], _gpu_kernels()
    assert any(block for _, block in kernels) and len(kernels) > 30
    compiled = set()
    for k, block_dim in kernels:
        if block_dim is not None:
            assert k.func.__module__ == multigrid_rows.__name__
            k.module.options["block_dim"] = block_dim
        if (k.module, block_dim) in compiled:  # (kernels made together share a module)
            continue
        compiled.add((k.module, block_dim))
        try:
            wp.compile_aot_module(k.module, arch=90, module_dir=tmp_path / k.key, use_ptx=True)
        except Exception as e:  # noqa: BLE001 (every kernel's error is reported, not the first's)
            failures.append(f"{k.key}: {type(e).__name__}: {e}")
    assert not failures, "\n".join(failures)
