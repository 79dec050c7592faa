"""The self-contact kernels a GPU runs (the drift test's and the velocities' tiled range passes, the counting sort,
the partner search) compile for sm_90 as the scene's CPU run typed them, blocks of RANGE_BLOCK threads (the tile
reductions' size), and the range passes' tile reductions are in the code. Runs where a CUDA device is present, or
with ``PD_CUDA_COMPILE=1`` (NVRTC alone)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels import modules
from particledyn.kernels.forces import contact as kernels


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_self_contact_kernels_compile_for_sm90(precision, tmp_path):
    b = pd.Builder()
    b.add_cloth_grid(40, 20, 0.01, origin=(0.0, 0.0, 0.0), mass=0.001, stiffness=100.0)
    b.add_cloth_grid(40, 20, 0.01, origin=(0.05, 0.0, 0.0075), mass=0.001, stiffness=100.0)
    b.self_contact(0.01)
    system = b.build(device="cpu", precision=precision)
    contact = system.forces[-1]
    v = wp.array(np.full((system.particle_count, 3), 0.3), dtype=system.precision.vec3, device="cpu")
    x = wp.array(system.positions(), dtype=system.precision.vec3, device="cpu")
    contact.rebuild(system, x, v)  # (the velocities' range passes, the sort, the partner search)
    contact.drift(system, x)
    contact.settle_ball(system, x)
    wanted = {k.key for k in (kernels.drift_range, kernels.fold_drift, kernels.velocity_range, kernels.fold_range,
                              kernels.displacement_spread, kernels.fold_max, kernels.bin_points, kernels.scatter_sorted,
                              kernels.gather_partners)}
    compiled, ptx = set(), ""
    for key, k in list(modules._overloads.items()):
        if key[0].key in wanted and k.module.name not in compiled:
            compiled.add(k.module.name)
            k.module.options["block_dim"] = kernels.RANGE_BLOCK
            out = tmp_path / f"m{len(compiled)}"
            wp.compile_aot_module(k.module, arch=90, module_dir=out, use_ptx=True)
            ptx += "".join(p.read_text() for p in out.rglob("*.ptx"))
    assert compiled and "scatter_sorted" in ptx and "drift_range" in ptx and "fold_drift" in ptx
    assert "bar.sync" in ptx or "barrier.sync" in ptx  # (the block's tile reductions)
