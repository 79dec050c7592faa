"""Kernels that assemble the implicit step's system matrix A = M + kx df/dx + kv df/dv as 3x3 blocks
(particledyn/assembly.py), filled in place in a BSR matrix of fixed pattern.

Every kernel runs one thread per block row and writes only that row's blocks, walking the row's
elements in a fixed order: no float atomics, the same bits run after run on every device.
"""

from typing import Any

import warp as wp

from .forces.springs import CSR_SPRINGS, csr_spring_jacobian, spring_jacobian_matrix
from .signatures import signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# A_ik = 0 for every block k of row i
@wp.func
def clear_row(offsets: wp.array(dtype=wp.int32), i: int, values: wp.array(dtype=Any)):
    for k in range(offsets[i], offsets[i + 1]):
        values[k] = type(values[k])()


# A_ii = kd D_i + km m_i I   (D_i: the forces' diagonal blocks of kx df/dx + kv df/dv); row i's other
# blocks = 0 (the forces' off-diagonal kernels add to them next)
@wp.kernel
def assemble_rows(
    # Model:
    mass: wp.array(dtype=Any),
    offsets: wp.array(dtype=wp.int32),
    diagonal: wp.array(dtype=wp.int32),
    # State in:
    d: wp.array(dtype=Any),
    km: Any,
    # out:
    values: wp.array(dtype=Any),
):
    i = wp.tid()
    clear_row(offsets, i, values)
    m = km * mass[i]
    values[diagonal[i]] = d[i] + wp.diag(wp.vector(m, m, m))


# A_ij -= J_s for each spring s = (i, j) at i, in spring order  (J_s = kx df_i/dx_i + kv df_i/dv_i;
# df_i/dx_j = -df_i/dx_i, so the off-diagonal block is -J_s; its diagonal share is in D_i)
# (block[k]: the position of slot k's block A_ij in the matrix's values)
@wp.kernel
@signature(model={**CSR_SPRINGS, "block": wp.array(dtype=wp.int32)},
           state={"x": wp.array(dtype=Any), "v": wp.array(dtype=Any), "kx": Any, "kv": Any},
           out={"values": wp.array(dtype=Any)})
def spring_offdiagonal_rows(offsets, other, cls, ks, kd, rest, block, x, v, kx, kv, values):
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    for k in range(offsets[i], offsets[i + 1]):
        _j, lh, a, c = csr_spring_jacobian(other, cls, ks, kd, rest, k, i, x, v, xi, vi, kx, kv)
        b = block[k]
        values[b] = values[b] - spring_jacobian_matrix(lh, a, c)


# The nails' filter S A S + (I - S) t I: a nailed row and column keep only their diagonal block,
# t I with t = trace(A_ii) / 3 (1 if that is not positive), so the matrix stays definite and the
# nailed unknowns decouple
@wp.kernel
def filter_rows(
    # Model:
    free: wp.array(dtype=Any),
    offsets: wp.array(dtype=wp.int32),
    columns: wp.array(dtype=wp.int32),
    diagonal: wp.array(dtype=wp.int32),
    # out:
    values: wp.array(dtype=Any),
):
    i = wp.tid()
    zero = type(free[i])(0.0)
    if free[i] == zero:
        dk = diagonal[i]
        a = values[dk]
        t = (a[0, 0] + a[1, 1] + a[2, 2]) / type(zero)(3.0)
        if not (t > zero):
            t = type(zero)(1.0)
        clear_row(offsets, i, values)
        values[dk] = wp.diag(wp.vector(t, t, t))
        return
    for k in range(offsets[i], offsets[i + 1]):
        if free[columns[k]] == zero:
            values[k] = type(values[k])()
