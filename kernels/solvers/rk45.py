"""Kernels of the adaptive Dormand-Prince 5(4) solver, on flat phase-space arrays.

Unused stage slots are passed the first stage with a zero coefficient, so one kernel serves
every stage.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = y + h (a1 k1 + a2 k2 + ... + a6 k6)   (a stage's argument, or the 5th-order solution)
@wp.kernel
def rk_stage(
    y: wp.array(dtype=Any),
    k1: wp.array(dtype=Any),
    k2: wp.array(dtype=Any),
    k3: wp.array(dtype=Any),
    k4: wp.array(dtype=Any),
    k5: wp.array(dtype=Any),
    k6: wp.array(dtype=Any),
    a: wp.array(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    s = a[0] * k1[i] + a[1] * k2[i] + a[2] * k3[i] + a[3] * k4[i] + a[4] * k5[i] + a[5] * k6[i]
    out[i] = y[i] + h * s


# w_i = (h sum_j e_j k_j / (atol + rtol max(|y0_i|, |y1_i|)))^2   (scaled squared error estimate)
@wp.kernel
def rk_error(
    y0: wp.array(dtype=Any),
    y1: wp.array(dtype=Any),
    k1: wp.array(dtype=Any),
    k2: wp.array(dtype=Any),
    k3: wp.array(dtype=Any),
    k4: wp.array(dtype=Any),
    k5: wp.array(dtype=Any),
    k6: wp.array(dtype=Any),
    e: wp.array(dtype=Any),
    h: Any,
    atol: Any,
    rtol: Any,
    # out:
    w_out: wp.array(dtype=Any),
):
    i = wp.tid()
    s = e[0] * k1[i] + e[1] * k2[i] + e[2] * k3[i] + e[3] * k4[i] + e[4] * k5[i] + e[5] * k6[i]
    q = h * s / (atol + rtol * wp.max(wp.abs(y0[i]), wp.abs(y1[i])))
    w_out[i] = q * q
