"""The multigrid V-cycle's row kernels with a block of threads per row (particledyn/solvers/multigrid.py,
``row_threads``): the same products as kernels/solvers/multigrid.py's one-thread-a-row kernels, for
the coarse levels' long rows (6x6 blocks, ~20-30 a row) and the restriction's long columns of P
(~30-50 blocks), where one thread walking a row in order is a chain of dependent loads: here each of
a block's threads sums every block_dim-th block of the row, then the block's tile sum (a fixed
tree of warp shuffles, no atomics: the same bits run after run for one block_dim) combines them.
Launched by ``wp.launch_tiled(..., block_dim=row_threads)``; on the CPU the same sums (one thread).
"""

from typing import Any

import warp as wp

from ..signatures import signature
from .multigrid import PRODUCT, RESIDUAL, SMOOTH, TRANSPOSED_PRODUCT, store_product

wp.set_module_options({"enable_backward": False})


# this thread's share of (A y)_i: zero + the blocks k = offsets[i] + thread, + block_dim, ... of row i
@wp.func
def thread_row_product(offsets: wp.array(dtype=wp.int32), columns: wp.array(dtype=wp.int32),
                       values: wp.array(dtype=Any), y: wp.array(dtype=Any), i: int, thread: int, zero: Any):
    acc = zero
    for k in range(offsets[i] + thread, offsets[i + 1], wp.block_dim()):
        acc = acc + values[k] * y[columns[k]]
    return acc


# x_i = c (A y)_i + a x_i   (a = 0: x = c A y, without reading x; a block of threads per row)
@wp.kernel
@signature(**PRODUCT)
def product(offsets, columns, values, y, c, a, x):
    i, thread = wp.tid()
    part = thread_row_product(offsets, columns, values, y, i, thread, type(x[i])())
    total = wp.tile_sum(wp.tile(part, preserve_type=True))[0]
    if thread == 0:
        store_product(x, i, c, a, total)


# r_i = b_i - (A x)_i   (a block of threads per row)
@wp.kernel
@signature(**RESIDUAL)
def residual(offsets, columns, values, b, x, r_out):
    i, thread = wp.tid()
    part = thread_row_product(offsets, columns, values, x, i, thread, type(b[i])())
    total = wp.tile_sum(wp.tile(part, preserve_type=True))[0]
    if thread == 0:
        r_out[i] = b[i] - total


# x_out_i = x_i + c W_i (b_i - (A x)_i)   (one weighted block-Jacobi sweep, c its own factor; a block of
# threads per row)
@wp.kernel
@signature(**SMOOTH)
def smooth(offsets, columns, values, winv, b, x, c, x_out):
    i, thread = wp.tid()
    part = thread_row_product(offsets, columns, values, x, i, thread, type(b[i])())
    total = wp.tile_sum(wp.tile(part, preserve_type=True))[0]
    if thread == 0:
        x_out[i] = x[i] + c * (winv[i] * (b[i] - total))


# x_J = sum over the blocks k of P's column J (rows i_k) of P_k^T y_(i_k)   (the restriction R = P^T;
# a block of threads per column)
@wp.kernel
@signature(**TRANSPOSED_PRODUCT)
def transposed_product(offsets, rows, blocks, p_values, y, x):
    j, thread = wp.tid()
    acc = type(x[j])()
    for k in range(offsets[j] + thread, offsets[j + 1], wp.block_dim()):
        acc = acc + wp.transpose(p_values[blocks[k]]) * y[rows[k]]
    total = wp.tile_sum(wp.tile(acc, preserve_type=True))[0]
    if thread == 0:
        x[j] = total
