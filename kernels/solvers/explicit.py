"""Kernels of the explicit Runge-Kutta solvers (particledyn/solvers/explicit.py), on flat phase-space arrays."""

from typing import Any

import warp as wp

from .. import fused
from ..signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = a + h * b
@wp.kernel
@named(REFERENCE)
def axpy(
    a: wp.array(dtype=Any),
    b: wp.array(dtype=Any),
    h,
    # out:
    out,
):
    i = wp.tid()
    out[i] = a[i] + h * b[i]


# RK4: out = y + h/6 (k1 + 2 k2 + 2 k3 + k4)
@wp.kernel
@named(REFERENCE)
def rk4_combine(
    y,
    k1: wp.array(dtype=Any),
    k2: wp.array(dtype=Any),
    k3: wp.array(dtype=Any),
    k4: wp.array(dtype=Any),
    h,
    # out:
    out,
):
    i = wp.tid()
    two = type(h)(2.0)
    out[i] = y[i] + (h / type(h)(6.0)) * (k1[i] + two * k2[i] + two * k3[i] + k4[i])


# --- fused stages (the fast path): one launch per stage, evaluation and update together ----------
# ev: a kernels.fused.Evaluation (the scene's applied / contact / respond functions).


def make_rk_stage(ev, kind):
    """One stage of an explicit Runge-Kutta method whose stage j + 1 depends only on stage j (Euler,
    midpoint, RK4), evaluation and update fused: k_j = f(Y_j) at t + c_j h, then either the next
    stage's argument Y_{j+1} = y + (a_{j+1,j} h) k_j, or (last stage) y1 = y + hb sum_l w_l k_l with
    the colliders' response and the watchdog. The weighted sum is carried in the sums (RK4: k1 + 2 k2
    + 2 k3 + k4, added in that order, as the reference kernel rk4_combine does).

    ``kind``: (first, last, second, four) fixed when the kernel is compiled (the other stages' branches
    left out; the ``first`` and ``last`` arguments repeat it). The sum's position part skips a round
    trip through memory: k_1's is y's velocity, so the first stage does not store it and the second
    stage adds ``w_prev`` v_y in its place (the same product, so the same bits). ``four`` (RK4, whose stage arguments are kept in
    three buffers): no stage stores the position part; the last adds it up in the same order from
    k_l's position parts, the stage arguments' velocities y_v, ``v_2``, ``v_3`` and its own (24 B
    per particle fewer per step than storing it: written by stage 2, read and written by stage 3,
    read by stage 4)."""
    vec3, scalar = ev.vec3, ev.scalar
    fixed_first, fixed_last, fixed_second, four = (bool(k) for k in kind)

    @ev.kernel()
    def rk_stage(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        y_x, y_v, arg_x, arg_v, clock_in, ext,
        v_2: wp.array(dtype=vec3),
        v_3: wp.array(dtype=vec3),
        # The stage: its time offset, weight, next-stage coefficient; first / last; the final factor
        t_offset: wp.float64,
        w: scalar,
        w_prev: scalar,
        w_1: scalar,
        w_2: scalar,
        w_3: scalar,
        coef: scalar,
        first: int,
        last: int,
        hb: scalar,
        h, dt, limit,
        # out:
        acc, sum_x, sum_v, a0, flag, out_x, out_v, clock_out,
    ):
        i = wp.tid()
        if flag[0] != fused.NO_BLOWUP:
            return
        is_first = wp.static(fixed_first)
        is_last = wp.static(fixed_last)
        if is_last and i == 0:
            fused.advance_clock(clock_in, dt, clock_out)
        if free[i] == scalar(0.0):  # nailed: k = 0, every stage argument is y
            ev.discard(i, acc)
            out_x[i] = y_x[i]
            out_v[i] = y_v[i]
            return
        xi = arg_x[i]
        vi = arg_v[i]
        f0 = ev.applied(F, i, arg_x, arg_v, mass[i], scalar(clock_in[0] + t_offset), ext, acc)
        kv = ev.contact(F, i, xi, vi, f0, inv_mass[i], free[i], scalar(clock_in[0] + t_offset)) * inv_mass[i]
        kx = vi
        if wp.static(ev.has_respond):
            if is_first:
                a0[i] = f0 * (inv_mass[i] * free[i])
        sx = w * kx
        sv = w * kv
        if wp.static(four):  # the position part only in the last stage: ((w_1 k_1 + w_2 k_2) + w_3 k_3) + w_4 k_4
            if wp.static(fixed_last):
                sx = w_1 * y_v[i] + w_2 * v_2[i]
                sx = sx + w_3 * v_3[i]
                sx = sx + w * kx
            if wp.static(not fixed_first):
                sv = sum_v[i] + sv
        elif wp.static(fixed_second):
            sx = w_prev * y_v[i] + sx  # the first stage's w_1 k_1 (position part: w_1 v_y), not stored
            sv = sum_v[i] + sv
        elif not is_first:
            sx = sum_x[i] + sx
            sv = sum_v[i] + sv
        if not is_last:
            if not wp.static(fixed_first or four):  # computed again by a later stage
                sum_x[i] = sx
            sum_v[i] = sv
            out_x[i] = y_x[i] + coef * kx
            out_v[i] = y_v[i] + coef * kv
            return
        x1 = y_x[i] + hb * sx
        v1 = y_v[i] + hb * sv
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, i, y_x[i], y_v[i], a0[i], x1, v1, free[i], h, scalar(clock_in[0]))
        fused.store_checked(i, x1, v1, limit, clock_in, flag, out_x, out_v)

    return fused.responding(rk_stage, fixed_last)  # (the last stage responds)
