"""Kernels of the adaptive Dormand-Prince 8(5,3) solver (particledyn/solvers/dop853.py), on the
phase-space state seen as 2n 3-vectors [x_0 .. x_{n-1}, v_0 .. v_{n-1}] (one thread per vector).

The stages k_j are the rows of one 2-D array ``k`` [13, 2n] and the tableau's rows are a device
array ``a`` [13, 12] (row s: the coefficients of stage s's argument; row 12: the 8th-order
weights b), so one kernel combines the stages of every argument.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = y + h (a_s0 k_0 + a_s1 k_1 + ... + a_s,n-1 k_n-1)   (a stage's argument, or with s = 12 the solution)
@wp.kernel
def rk_stage(
    # Model:
    a: wp.array2d(dtype=Any),
    row: int,
    count: int,
    # State in:
    y: wp.array(dtype=Any),
    k: wp.array2d(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    s = a[row, 0] * k[0, i]
    for j in range(1, count):
        s = s + a[row, j] * k[j, i]
    out[i] = y[i] + h * s


# w_i = (|err5_i / sc_i|^2, |err3_i / sc_i|^2)  with err_i = sum_j e_j k_j,i and sc_i = atol + rtol max(|y0_i|, |y1_i|)
# (componentwise quotients of 3-vectors; |.|^2 sums the vector's three components)
@wp.kernel
def dop853_error(
    # Model:
    e: wp.array2d(dtype=Any),
    # State in:
    y0: wp.array(dtype=Any),
    y1: wp.array(dtype=Any),
    k: wp.array2d(dtype=Any),
    atol: Any,
    rtol: Any,
    # out:
    w_out: wp.array(dtype=Any),
):
    i = wp.tid()
    e5 = e[0, 0] * k[0, i]
    e3 = e[1, 0] * k[0, i]
    for j in range(1, 12):
        e5 = e5 + e[0, j] * k[j, i]
        e3 = e3 + e[1, j] * k[j, i]
    sc = rtol * wp.max(wp.abs(y0[i]), wp.abs(y1[i])) + type(y0[i])(atol, atol, atol)
    q5 = wp.cw_div(e5, sc)
    q3 = wp.cw_div(e3, sc)
    w_out[i] = wp.vector(wp.dot(q5, q5), wp.dot(q3, q3))
