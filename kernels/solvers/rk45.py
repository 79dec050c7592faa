"""Kernels of the adaptive Dormand-Prince 5(4) solver, on flat phase-space arrays.

Unused stage slots are passed the first stage with a zero coefficient, so one kernel serves
every stage.
"""

from typing import Any

import warp as wp

from .. import stepper

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = y + h (a1 k1 + a2 k2 + ... + a6 k6)   (a stage's argument, or the 5th-order solution; the terms
# with a_j = 0 for j > 1 left out: the unused slots and B5's zero)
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
    zero = type(h)(0.0)
    s = a[0] * k1[i]
    if a[1] != zero:
        s = s + a[1] * k2[i]
    if a[2] != zero:
        s = s + a[2] * k3[i]
    if a[3] != zero:
        s = s + a[3] * k4[i]
    if a[4] != zero:
        s = s + a[4] * k5[i]
    if a[5] != zero:
        s = s + a[5] * k6[i]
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


# --- fused stages (the fast path): one launch per stage, evaluation and combination together --------
# On 3-vectors of the state [x_0 .. x_{n-1}, v_0 .. v_{n-1}] (the same arithmetic per component as
# the flat kernels above). The stages are the rows of k [7, 2n]: stage j's row is j, but the first
# and the last (FSAL) swap between rows 0 and 6 on each accepted step (r0: the row of stage 0). The
# tableau is a [6, 6] array (row m: the coefficients of stage m + 1's argument on the slots k_0 ..
# k_5, a slot beyond stage m holding k_0 with coefficient 0, as rk_stage is called).


@wp.func
def stage_row(j: int, r0: int):
    if j == 0:
        return r0
    if j == 6:
        return 6 - r0
    return j


# out = y + h[0] (a_00 k_0 + a_01 k_0 + ... + a_05 k_0)   (stage 1's argument, rk_stage's sum: zero terms left out)
@wp.kernel
def first_argument(
    # Model:
    a: wp.array2d(dtype=Any),
    r0: int,
    # State in:
    y: wp.array(dtype=Any),
    k: wp.array2d(dtype=Any),
    h: wp.array(dtype=Any),
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    s = a[0, 0] * k[r0, i]
    for q in range(1, 6):
        if a[0, q] != type(a[0, 0])(0.0):
            s = s + a[0, q] * k[r0, i]
    out[i] = y[i] + h[0] * s


def make_fused_stage(ev):
    """Stage m (1 .. 6) of an RK45 step, fused (ev: a kernels.stepper.Evaluation): the fused
    derivative k_m = [v, F'/m] at stage m's argument and time clock[0] (the code of
    make_derivative_kernel), then per particle either (m < 6) stage m + 1's argument y + h[0]
    sum_q a_mq K_q (rk_stage's sum, its zero terms left out; m = 5: the solution y1), or (m = 6, the FSAL stage at y1) the
    scaled squared error terms of rk_error. One thread per particle i: vectors i (x) and n + i (v)."""
    S, vec3, scalar = ev.comp.struct, ev.vec3, ev.scalar
    derivative = ev.derivative

    # y + h sum_q a_mq K_q of state vector j (K_q: stage q for q <= m, else stage 0)
    @wp.func
    def combination(a: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), m: int, r0: int, j: int, y: vec3,
                    h: scalar):
        s = a[m, 0] * k[r0, j]
        for q in range(1, 6):
            if a[m, q] != scalar(0.0):
                row = r0
                if q <= m:
                    row = q
                s = s + a[m, q] * k[row, j]
        return y + h * s

    # (h sum_q e_q k_q / (atol + rtol max(|y0|, |y1|)))^2 componentwise, over k_0, k_2 .. k_6
    @wp.func
    def error_terms(e: wp.array(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int, j: int, y0: vec3, y1: vec3,
                    h: scalar, atol: scalar, rtol: scalar):
        s = e[0] * k[r0, j] + e[1] * k[2, j] + e[2] * k[3, j] + e[3] * k[4, j] + e[4] * k[5, j] + e[5] * k[6 - r0, j]
        q = wp.cw_div(h * s, vec3(atol, atol, atol) + rtol * wp.max(wp.abs(y0), wp.abs(y1)))
        return wp.cw_mul(q, q)

    @wp.kernel(module="unique", module_options=stepper.KERNEL_OPTIONS)
    def rk45_stage(
        # Model:
        F: S,
        mass: wp.array(dtype=scalar),
        inv_mass: wp.array(dtype=scalar),
        free: wp.array(dtype=scalar),
        a: wp.array2d(dtype=scalar),
        e: wp.array(dtype=scalar),
        # The stage and the FSAL row:
        m: int,
        r0: int,
        # State in:
        y: wp.array(dtype=vec3),
        arg_x: wp.array(dtype=vec3),
        arg_v: wp.array(dtype=vec3),
        clock: wp.array(dtype=wp.float64),
        h: wp.array(dtype=scalar),
        ext: wp.array(dtype=vec3),
        atol: scalar,
        rtol: scalar,
        # out:
        acc: wp.array(dtype=vec3),
        k: wp.array2d(dtype=vec3),
        out: wp.array(dtype=vec3),
        w_out: wp.array(dtype=vec3),
    ):
        i = wp.tid()
        n = arg_x.shape[0]
        kx, kv = derivative(F, i, arg_x, arg_v, mass, inv_mass, free, scalar(clock[0]), ext, acc)
        k[stage_row(m, r0), i] = kx
        k[stage_row(m, r0), n + i] = kv
        hs = h[0]
        if m == 6:
            w_out[i] = error_terms(e, k, r0, i, y[i], arg_x[i], hs, atol, rtol)
            w_out[n + i] = error_terms(e, k, r0, n + i, y[n + i], arg_v[i], hs, atol, rtol)
            return
        out[i] = combination(a, k, m, r0, i, y[i], hs)
        out[n + i] = combination(a, k, m, r0, n + i, y[n + i], hs)

    return rk45_stage
