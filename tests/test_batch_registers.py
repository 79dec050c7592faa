"""The batched symplectic step's CUDA register cap (kernels/batch.py ``SYMPLECTIC_MAX_REGISTERS``)
reaches the code NVRTC compiles (the oracle: the ``.maxnreg`` directive of its sm_90 PTX). Runs
where a CUDA device is present, or with ``PD_CUDA_COMPILE=1``."""

from __future__ import annotations

import os

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn import batch as batch_module
from particledyn.bench import cloth_scene
from particledyn.kernels import batch as bk


def shard(worlds: int = 2):
    b = cloth_scene(8)
    vary = batch_module.parse_vary({"stiffness_scale": np.linspace(0.8, 1.2, worlds)}, worlds, b)
    return batch_module.Shard(b, vary, worlds, device="cpu")


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
def test_the_gpu_step_carries_its_register_cap(monkeypatch, tmp_path):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    s = shard()
    ev = bk.BatchEvaluation(s.comp, s.precision, cpu=False, vary_mass=False, vary_dt=False)
    kernel = bk.make_symplectic_euler_step(ev, bk.SYMPLECTIC_MAX_REGISTERS)
    wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path, use_ptx=True)
    ptx = "".join(p.read_text() for p in tmp_path.rglob("*.ptx"))
    assert f".maxnreg {bk.SYMPLECTIC_MAX_REGISTERS}" in ptx
