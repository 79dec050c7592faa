"""Self-contact's cell table: each cell's first particle (the CPU's: a binary search every CELL_FAN table entries and
a walk between; the GPU's: a bisection an entry in its block's window of keys) is NumPy's lower bound of every cell
in the sorted keys."""

import os

import numpy as np
import pytest
import warp as wp

from particledyn.kernels.forces import contact as kernels


@pytest.mark.parametrize("kernel", ["walk", "window"])
@pytest.mark.parametrize("case", ["spread", "clustered", "one-cell", "first-and-last", "beyond-a-window"])
def test_the_cell_table_is_the_lower_bound_of_every_cell(case, kernel):
    cells, n = 1 << 12, 3000
    if case == "beyond-a-window":  # (more entries than a window of the GPU's kernel, a partial last one)
        cells = 3 * kernels.CELL_BLOCK * kernels.CELL_FAN + 1000
    rng = np.random.default_rng(7)
    if case == "spread":
        keys = rng.integers(0, cells, n)
    elif case == "clustered":  # a few hashed rows of consecutive cells, long empty runs between them (a cloth)
        rows = rng.integers(0, cells - 40, 5)
        keys = (rows[rng.integers(0, 5, n)] + rng.integers(0, 40, n)) % cells
    elif case == "one-cell":
        keys = np.full(n, 1234)
    elif case == "first-and-last":
        keys = np.where(rng.random(n) < 0.5, 0, cells - 1)
    else:
        keys = rng.integers(0, cells, n) // 7
    keys = np.sort(keys).astype(np.int32)
    expect = np.searchsorted(keys, np.arange(cells + 1), side="left").astype(np.int32)
    k = wp.array(keys, dtype=wp.int32, device="cpu")
    search = wp.full(cells + 1, -7, dtype=wp.int32, device="cpu")
    if kernel == "walk":
        wp.launch(kernels.cell_starts, dim=-(-(cells + 1) // kernels.CELL_FAN), inputs=[n, cells, k],
                  outputs=[search], device="cpu")
    else:
        span = kernels.CELL_BLOCK * kernels.CELL_FAN
        wp.launch(kernels.cell_starts_windowed, dim=-(-(cells + 1) // span) * kernels.CELL_BLOCK, inputs=[n, cells, k],
                  outputs=[search], device="cpu")
    np.testing.assert_array_equal(search.numpy(), expect)


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
def test_the_gpu_cell_table_compiles_for_sm90(tmp_path):
    module = kernels.cell_starts.module
    wp.compile_aot_module(module, arch=90, module_dir=tmp_path / "cells", use_ptx=True)
    ptx = "".join(p.read_text() for p in (tmp_path / "cells").rglob("*.ptx"))
    assert "cell_starts" in ptx
