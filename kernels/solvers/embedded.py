"""Kernels of the embedded Runge-Kutta pairs, Dormand-Prince 5(4) and 8(5,3) (particledyn/solvers/rk45.py,
dop853.py): one set of kernels for both, parameterized by the tableau.

The stages k_j are the rows of one 2-D array ``k`` and the tableau's rows are a device array ``a``
(row s: the coefficients of stage s's argument on the stages before it; the last row the weights
of the solution, the argument of the FSAL stage), so one kernel forms every stage's argument. The
reference kernels work on flat arrays (RK45) or 3-vector views (DOP853) of the state; the fused
stages (the fast path) on its 2n 3-vectors [x_0 .. x_{n-1}, v_0 .. v_{n-1}], one thread per particle.
The error estimates are the methods' own: RK45's E = B5 - B4 on the stages (the FSAL stage
included), DOP853's 5th- and 3rd-order estimates (the FSAL stage not included).
"""

from typing import Any, NamedTuple

import warp as wp

from .. import fused
from ..signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# --- the reference path: one launch per combination ---------------------------------------------------


# out = y + h (a_s0 k_0 + a_s1 k_1 + ... + a_s,n-1 k_n-1)   (stage s's argument, or with the last row the
# solution; the terms with a_sj = 0, j > 0, left out, as the fused stages' sums do)
@wp.kernel
@named(REFERENCE)
def rk_stage(
    # Model:
    a: wp.array2d(dtype=Any),
    row: int,
    count: int,
    # State in:
    y, k, h,
    # out:
    out,
):
    i = wp.tid()
    s = a[row, 0] * k[0, i]
    for j in range(1, count):
        if a[row, j] != type(h)(0.0):
            s = s + a[row, j] * k[j, i]
    out[i] = y[i] + h * s


# w_i = (h sum_j e_j k_j / (atol + rtol max(|y0_i|, |y1_i|)))^2   (RK45's scaled squared error estimate,
# E on the stages k_0, k_2 .. k_6: k_1's weight is 0)
@wp.kernel
@named(REFERENCE)
def rk45_error(
    # Model:
    e: wp.array(dtype=Any),
    # State in:
    y0, y1, k, h, atol, rtol,
    # out:
    w_out,
):
    i = wp.tid()
    s = e[0] * k[0, i] + e[1] * k[2, i] + e[2] * k[3, i] + e[3] * k[4, i] + e[4] * k[5, i] + e[5] * k[6, i]
    q = h * s / (atol + rtol * wp.max(wp.abs(y0[i]), wp.abs(y1[i])))
    w_out[i] = q * q


# (|err5 / sc|^2, |err3 / sc|^2) with sc = atol + rtol max(|y0|, |y1|): DOP853's error terms of a state
# 3-vector y0 -> y1 whose error sums are err5, err3 (componentwise quotients, |.|^2 sums the three)
@wp.func
def dop853_terms(e5: Any, e3: Any, y0: Any, y1: Any, atol: Any, rtol: Any):
    sc = rtol * wp.max(wp.abs(y0), wp.abs(y1)) + type(y0)(atol, atol, atol)
    q5 = wp.cw_div(e5, sc)
    q3 = wp.cw_div(e3, sc)
    return wp.vector(wp.dot(q5, q5), wp.dot(q3, q3))


# w_i = dop853_terms(err5_i, err3_i, y0_i, y1_i)  with err_i = sum_j e_j k_j,i (zero e_j, j > 0, left out)
@wp.kernel
@named(REFERENCE)
def dop853_error(
    # Model:
    e: wp.array2d(dtype=Any),
    # State in:
    y0, y1, k, atol, rtol,
    # out:
    w_out,
):
    i = wp.tid()
    e5 = e[0, 0] * k[0, i]
    e3 = e[1, 0] * k[0, i]
    for j in range(1, 12):
        if e[0, j] != type(atol)(0.0):
            e5 = e5 + e[0, j] * k[j, i]
        if e[1, j] != type(atol)(0.0):
            e3 = e3 + e[1, j] * k[j, i]
    w_out[i] = dop853_terms(e5, e3, y0[i], y1[i], atol, rtol)


# --- the fast path: one launch per stage, evaluation and combination together ---------------------------
# The stage rows of k: stage j's row is j, but the first and the last (FSAL) swap between rows 0 and
# ``last`` on each accepted step (r0: the row of stage 0), so no copy passes the last stage on.


class Method(NamedTuple):
    """What the fused stages need of a pair's tableau (hashable: the kernels are cached by it).

    Attributes:
        last: The FSAL stage's index (RK45: 6, DOP853: 12); the stage array has last + 1 rows.
        pattern: The tableau's non-zero pattern (rows, e5, e3; see :func:`generated_sums`): the sums are
            generated, unrolled over it (DOP853), the error terms formed with the solution (its
            estimates do not use the FSAL stage). None: the sums loop over a dense ``a`` [last, last]
            (row m: stage m + 1's argument) and the FSAL stage forms the error terms (RK45's E uses it).
    """

    last: int
    pattern: tuple | None = None

    @property
    def first_row(self) -> int:
        """The tableau row of stage 1's argument (0 in the dense layout, else 1)."""
        return 0 if self.pattern is None else 1


_rows: dict = {}


def stage_row_func(last: int):
    """``stage_row(j, r0)``: the row of stage j in ``k`` when stage 0 is in row r0 (0 or ``last``)."""
    func = _rows.get(last)
    if func is None:
        # row(j) = r0 for j = 0, last - r0 for the FSAL stage j = last, else j
        @wp.func
        def stage_row(j: int, r0: int):
            if j == 0:
                return r0
            if j == last:
                return last - r0
            return j

        func = _rows[last] = stage_row
    return func


# out = y + h[0] a_r0 k_0   (stage 1's argument from tableau row ``row``; h read from a device array)
@wp.kernel
@named(REFERENCE)
def first_argument(
    # Model:
    a: wp.array2d(dtype=Any),
    row: int,
    r0: int,
    # State in:
    y, k,
    h: wp.array(dtype=Any),
    # out:
    out,
):
    i = wp.tid()
    out[i] = y[i] + h[0] * (a[row, 0] * k[r0, i])


_generated: dict = {}


def generated_sums(vec3, scalar, rows: tuple, e5: tuple, e3: tuple):
    """Generated @wp.func sums of the fused stages, unrolled over the tableau's non-zero entries (the
    reference kernels' sums and order, without their loop):

    - ``combination(a, k, r0, m, row)``: a_row,0 k_0 + a_row,j1 k_j1 + ... of state vector m
      (``rows[row]``: the columns j > 0 with a_row,j != 0; 0 for rows beyond the table);
    - ``error_sums(e, k, r0, m)``: (sum_j E5_j k_j, sum_j E3_j k_j) of state vector m (``e5``, ``e3``:
      their non-zero columns j > 0).
    """
    key = (scalar.__name__, rows, e5, e3)
    made = _generated.get(key)
    if made is not None:
        return made

    def terms(array, row, columns):
        out = f"{array}[{row}, 0] * k[r0, m]"
        return out + "".join(f" + {array}[{row}, {j}] * k[{j}, m]" for j in columns)

    lines = ["@wp.func\ndef combination(a: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int,"
             " m: int, row: int):"]
    for row, columns in enumerate(rows):
        if row:
            lines.append(f"    if row == {row}:\n        return {terms('a', row, columns)}")
    lines.append("    return vec3()\n")
    lines.append("@wp.func\ndef error_sums(e: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int,"
                 " m: int):")
    lines.append(f"    return {terms('e', 0, e5)}, {terms('e', 1, e3)}\n")
    made = _generated[key] = fused.generated_functions("\n".join(lines), ("combination", "error_sums"),
                                                       {"vec3": vec3, "scalar": scalar}, "dop853-sums", key)
    return made


def fused_error_terms(vec3, scalar, rows: tuple, e5: tuple, e3: tuple):
    """The unrolled fused stages' ``error_terms(e, k, r0, m, y0, y1, atol, rtol)``: (|err5 / sc|^2,
    |err3 / sc|^2) of state vector m (dop853_error's terms), the error sums :func:`generated_sums`'s;
    made once per (precision, tableau pattern), for the solo and the batched stages alike."""
    key = ("error_terms", scalar.__name__, rows, e5, e3)
    made = _generated.get(key)
    if made is not None:
        return made
    error_sums = generated_sums(vec3, scalar, rows, e5, e3)[1]

    # dop853_terms of state vector m, as dop853_error
    @wp.func
    def error_terms(e: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int, m: int, y0: vec3, y1: vec3,
                    atol: scalar, rtol: scalar):
        e5, e3 = error_sums(e, k, r0, m)
        return dop853_terms(e5, e3, y0, y1, atol, rtol)

    _generated[key] = error_terms
    return error_terms


def stage_tail(vec3, scalar, method: Method):
    """``tail(a, e, k, s, r0, m, n, y_x, y_v, arg_x, arg_v, h, atol, rtol)``: what a fused stage s
    computes per particle m after writing k_s into the stage rows ``k`` (vectors m and n + m): ``(x1,
    v1, w_x, w_v, next, error)``, the next argument y + h sum_j a_{s+1,j} k_j (rk_stage's sum and order,
    its zero terms left out; after stage last - 1 the solution y1) where ``next`` != 0 and the error
    terms (rk45_error's or dop853_error's) where ``error`` != 0: RK45's at the FSAL stage (its estimate
    uses it, y1 being the stage's argument), DOP853's with the solution. Made once per (precision,
    method), for the solo and the batched stages alike."""
    key = ("tail", scalar.__name__, method)
    made = _generated.get(key)
    if made is not None:
        return made
    last = method.last
    if method.pattern is not None:
        vec2 = stage_types(scalar, method)[1]
        combination = generated_sums(vec3, scalar, *method.pattern)[0]
        error_terms = fused_error_terms(vec3, scalar, *method.pattern)

        # the unrolled sums (DOP853): stage s + 1's argument; with the solution, its error terms
        @wp.func
        def tail(a: wp.array2d(dtype=scalar), e: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), s: int,
                 r0: int, m: int, n: int, y_x: vec3, y_v: vec3, arg_x: vec3, arg_v: vec3, h: scalar, atol: scalar,
                 rtol: scalar):
            if s == last:
                return vec3(), vec3(), vec2(), vec2(), 0, 0
            row = s + 1
            sx = combination(a, k, r0, m, row)
            sv = combination(a, k, r0, n + m, row)
            x1 = y_x + h * sx
            v1 = y_v + h * sv
            if row == last:
                return (x1, v1, error_terms(e, k, r0, m, y_x, x1, atol, rtol),
                        error_terms(e, k, r0, n + m, y_v, v1, atol, rtol), 1, 1)
            return x1, v1, vec2(), vec2(), 1, 0
    else:
        # y + h sum_q a_mq K_q of state vector j (K_q: stage q for q <= m, else stage 0)
        @wp.func
        def looped_combination(a: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), m: int, r0: int, j: int,
                               y: vec3, h: scalar):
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
        def looped_error_terms(e: wp.array(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int, j: int, y0: vec3,
                               y1: vec3, h: scalar, atol: scalar, rtol: scalar):
            s = (e[0] * k[r0, j] + e[1] * k[2, j] + e[2] * k[3, j] + e[3] * k[4, j] + e[4] * k[5, j]
                 + e[5] * k[6 - r0, j])
            q = wp.cw_div(h * s, vec3(atol, atol, atol) + rtol * wp.max(wp.abs(y0), wp.abs(y1)))
            return wp.cw_mul(q, q)

        # the dense loop (RK45): stage s + 1's argument; at the FSAL stage the error terms (y1: its argument)
        @wp.func
        def tail(a: wp.array2d(dtype=scalar), e: wp.array(dtype=scalar), k: wp.array2d(dtype=vec3), s: int,
                 r0: int, m: int, n: int, y_x: vec3, y_v: vec3, arg_x: vec3, arg_v: vec3, h: scalar, atol: scalar,
                 rtol: scalar):
            if s == last:
                return (vec3(), vec3(), looped_error_terms(e, k, r0, m, y_x, arg_x, h, atol, rtol),
                        looped_error_terms(e, k, r0, n + m, y_v, arg_v, h, atol, rtol), 0, 1)
            return (looped_combination(a, k, s, r0, m, y_x, h), looped_combination(a, k, s, r0, n + m, y_v, h),
                    vec3(), vec3(), 1, 0)

    _generated[key] = tail
    return tail


def stage_types(scalar, method: Method) -> tuple:
    """(the type of the error coefficients ``e``, of an error term) of a method's fused stages."""
    if method.pattern is not None:
        return wp.array2d(dtype=scalar), (wp.vec2d if scalar is wp.float64 else wp.vec2f)
    return wp.array(dtype=scalar), (wp.vec3d if scalar is wp.float64 else wp.vec3f)


def stage_arg_types(scalar, method: Method) -> dict:
    """The vocabulary of a method's fused stages, solo and batched (kernels/signatures.py's ``named``):
    the tableau ``a`` (row s: stage s's argument), the error coefficients ``e``, the stage ``s``, the
    error tolerances ``atol``, ``rtol``."""
    return {"a": wp.array2d(dtype=scalar), "e": stage_types(scalar, method)[0], "s": int, "atol": scalar,
            "rtol": scalar}


def make_fused_stage(ev, method: Method):
    """Stage s (1 .. last) of an embedded pair's step, fused (ev: a kernels.fused.Evaluation): the fused
    ev.derivative k_s = [v, F'/m] at stage s's argument and time clock[0] (make_derivative_kernel's
    code), then :func:`stage_tail`'s next argument and error terms. One thread per particle i:
    vectors i (x) and n + i (v)."""
    vec3, scalar = ev.vec3, ev.scalar
    stage_row = stage_row_func(method.last)
    tail = stage_tail(vec3, scalar, method)
    w_vec = stage_types(scalar, method)[1]

    @ev.kernel(stage_arg_types(scalar, method))
    def embedded_stage(
        # Model:
        F, mass, inv_mass, free, a, e,
        # The stage and the FSAL row:
        s,
        r0: int,
        # State in:
        y: wp.array(dtype=vec3),
        arg_x, arg_v, clock,
        h: wp.array(dtype=scalar),
        ext, atol, rtol,
        # out:
        acc,
        k: wp.array2d(dtype=vec3),
        out: wp.array(dtype=vec3),
        w_out: wp.array(dtype=w_vec),
    ):
        i = wp.tid()
        n = arg_x.shape[0]
        kx, kv = ev.derivative(F, i, arg_x, arg_v, mass, inv_mass, free, scalar(clock[0]), ext, acc)
        k[stage_row(s, r0), i] = kx
        k[stage_row(s, r0), n + i] = kv
        x1, v1, wx, wv, next_arg, error = tail(a, e, k, s, r0, i, n, y[i], y[n + i], arg_x[i], arg_v[i], h[0], atol,
                                               rtol)
        if next_arg != 0:
            out[i] = x1
            out[n + i] = v1
        if error != 0:
            w_out[i] = wx
            w_out[n + i] = wv

    return embedded_stage


# --- the step-size control: one copy for the solo solver (one world) and the batch (a thread a world) ----
# (on the device that steps the worlds, so a world gives the same bits alone and in a batch: a host's
# vectorized pow, SIMD on some CPUs, need not round as its scalar pow does)


# SciPy's controller after an attempt of error norm err (float64): accepted (err < 1): h1 = hs g, or
# max(hs g, h) for a step cut short at the outer step's end, with g = min(max_f, safety err^exponent)
# (max_f at err = 0; at most 1 right after a rejection); rejected: h1 = hs max(min_f, safety err^exponent)
# (min_f where err is not finite). Returns (accepted, h1).
@wp.func
def step_control(err: wp.float64, h: wp.float64, hs: wp.float64, final: wp.float64, rejected: wp.float64,
                 safety: wp.float64, min_factor: wp.float64, max_factor: wp.float64, exponent: wp.float64):
    one = wp.float64(1.0)
    if err < one:
        g = max_factor
        if err != wp.float64(0.0):
            g = wp.min(max_factor, safety * wp.pow(err, exponent))
        if rejected != wp.float64(0.0):
            g = wp.min(one, g)
        if final != wp.float64(0.0):
            return one, wp.max(hs * g, h)
        return one, hs * g
    f = min_factor
    if wp.isfinite(err):
        f = safety * wp.pow(err, exponent)
    return wp.float64(0.0), hs * wp.max(min_factor, f)


# RK45's error norm: sqrt(S / N), the RMS of the N scaled squared error terms whose sum is S
@wp.func
def rms_error(s: wp.float64, count: wp.float64):
    return wp.sqrt(s / count)


# DOP853's (Hairer's): |h| S5 / sqrt((S5 + 0.01 S3) N), 0 where both sums are 0
@wp.func
def combined_error(h: wp.float64, s5: wp.float64, s3: wp.float64, count: wp.float64):
    if s5 == wp.float64(0.0) and s3 == wp.float64(0.0):
        return wp.float64(0.0)
    return wp.abs(h) * s5 / wp.sqrt((s5 + wp.float64(0.01) * s3) * count)


#: Columns of the controller's input rows [worlds, 5] and output rows [worlds, 3].
CONTROL_IN = ("h", "hs", "final", "rejected", "going")
CONTROL_OUT = ("err", "accepted", "h1")


# RK45's err_w = rms_error(S_w, N) of world w's sum of error terms S_w
@wp.func
def rk45_world_error(sums: wp.array(dtype=Any), ctl_in: wp.array2d(dtype=wp.float64), w: int, count: wp.float64):
    return rms_error(wp.float64(sums[w]), count)


# DOP853's err_w = combined_error(hs_w, S5_w, S3_w, N) of world w's sums (S5, S3)
@wp.func
def dop853_world_error(sums: wp.array(dtype=Any), ctl_in: wp.array2d(dtype=wp.float64), w: int,
                       count: wp.float64):
    s = sums[w]
    return combined_error(ctl_in[w, 1], wp.float64(s[0]), wp.float64(s[1]), count)


def _control_kernel(world_error, name: str):
    """The step-size control kernel of a pair whose error norm is ``world_error`` (one of the two
    above), named ``name``."""

    # world w (going): err_w = world_error(its sums); (accepted, h1) = step_control
    @wp.kernel(name=name)
    def control(
        # Model:
        count: wp.float64,
        safety: wp.float64,
        min_factor: wp.float64,
        max_factor: wp.float64,
        exponent: wp.float64,
        # State in:
        sums: wp.array(dtype=Any),
        ctl_in: wp.array2d(dtype=wp.float64),
        # out:
        ctl_out: wp.array2d(dtype=wp.float64),
    ):
        w = wp.tid()
        if ctl_in[w, 4] == wp.float64(0.0):
            return
        err = world_error(sums, ctl_in, w, count)
        ok, h1 = step_control(err, ctl_in[w, 0], ctl_in[w, 1], ctl_in[w, 2], ctl_in[w, 3], safety, min_factor,
                              max_factor, exponent)
        ctl_out[w, 0] = err
        ctl_out[w, 1] = ok
        ctl_out[w, 2] = h1

    return control


#: RK45's control: err_w = sqrt(S_w / N) from world w's sum of error terms; (accepted, h1) = step_control.
rk45_control = _control_kernel(rk45_world_error, "rk45_control")
#: DOP853's control: err_w = |hs| S5 / sqrt((S5 + 0.01 S3) N) from world w's sums (S5, S3); (accepted, h1)
#: = step_control.
dop853_control = _control_kernel(dop853_world_error, "dop853_control")
