"""Kernels of the adaptive Dormand-Prince 8(5,3) solver (particledyn/solvers/dop853.py), on the
phase-space state seen as 2n 3-vectors [x_0 .. x_{n-1}, v_0 .. v_{n-1}] (one thread per vector).

The stages k_j are the rows of one 2-D array ``k`` [13, 2n] and the tableau's rows are a device
array ``a`` [13, 12] (row s: the coefficients of stage s's argument; row 12: the 8th-order
weights b), so one kernel combines the stages of every argument.
"""

import hashlib
import linecache
from typing import Any

import warp as wp

from .. import stepper

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = y + h (a_s0 k_0 + a_s1 k_1 + ... + a_s,n-1 k_n-1)   (a stage's argument, or with s = 12 the solution;
# the terms with a_sj = 0, j > 0, left out, as the fused stages' generated sums do)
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
        if a[row, j] != type(h)(0.0):
            s = s + a[row, j] * k[j, i]
    out[i] = y[i] + h * s


# w_i = (|err5_i / sc_i|^2, |err3_i / sc_i|^2)  with err_i = sum_j e_j k_j,i (zero e_j, j > 0, left out) and sc_i = atol + rtol max(|y0_i|, |y1_i|)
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
        if e[0, j] != type(atol)(0.0):
            e5 = e5 + e[0, j] * k[j, i]
        if e[1, j] != type(atol)(0.0):
            e3 = e3 + e[1, j] * k[j, i]
    sc = rtol * wp.max(wp.abs(y0[i]), wp.abs(y1[i])) + type(y0[i])(atol, atol, atol)
    q5 = wp.cw_div(e5, sc)
    q3 = wp.cw_div(e3, sc)
    w_out[i] = wp.vector(wp.dot(q5, q5), wp.dot(q3, q3))


# --- fused stages (the fast path): one launch per stage, evaluation and combination together --------
# The stage rows of k: stage j's row is j, but the first and the last (FSAL) swap between rows 0 and
# 12 on each accepted step (r0: the row of stage 0), so no copy passes the last stage on.


@wp.func
def stage_row(j: int, r0: int):
    if j == 0:
        return r0
    if j == 12:
        return 12 - r0
    return j


# out = y + h[0] a_10 k_0   (stage 1's argument; h read from a device array)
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
    out[i] = y[i] + h[0] * (a[1, 0] * k[r0, i])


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
    name = f"{scalar.__name__}_{hashlib.sha1(repr(key).encode()).hexdigest()[:10]}"  # (stable: Warp's disk cache)

    def terms(array, row, columns):
        out = f"{array}[{row}, 0] * k[r0, m]"
        return out + "".join(f" + {array}[{row}, {j}] * k[{j}, m]" for j in columns)

    lines = [f"@wp.func\ndef combination_{name}(a: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int,"
             f" m: int, row: int):"]
    for row, columns in enumerate(rows):
        if row:
            lines.append(f"    if row == {row}:\n        return {terms('a', row, columns)}")
    lines.append("    return vec3()\n")
    lines.append(f"@wp.func\ndef error_sums_{name}(e: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int,"
                 f" m: int):")
    lines.append(f"    return {terms('e', 0, e5)}, {terms('e', 1, e3)}\n")
    source = "\n".join(lines)
    filename = f"<particledyn-dop853-sums-{name}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {"wp": wp, "vec3": vec3, "scalar": scalar, "__name__": f"particledyn.kernels.solvers.dop853_{name}"}
    exec(compile(source, filename, "exec", dont_inherit=True), namespace)
    made = _generated[key] = (namespace[f"combination_{name}"], namespace[f"error_sums_{name}"])
    return made


def fused_error_terms(vec3, scalar, rows: tuple, e5: tuple, e3: tuple):
    """The fused stages' ``error_terms(e, k, r0, m, y0, y1, atol, rtol)``: (|err5 / sc|^2, |err3 /
    sc|^2) of state vector m (dop853_error's terms), the error sums :func:`generated_sums`'s; made
    once per (precision, tableau pattern), for the solo and the batched stages alike."""
    key = ("error_terms", scalar.__name__, rows, e5, e3)
    made = _generated.get(key)
    if made is not None:
        return made
    error_sums = generated_sums(vec3, scalar, rows, e5, e3)[1]
    vec2 = wp.vec2d if scalar is wp.float64 else wp.vec2f

    # (|err5 / sc|^2, |err3 / sc|^2) of state vector m, as dop853_error
    @wp.func
    def error_terms(e: wp.array2d(dtype=scalar), k: wp.array2d(dtype=vec3), r0: int, m: int, y0: vec3, y1: vec3,
                    atol: scalar, rtol: scalar):
        e5, e3 = error_sums(e, k, r0, m)
        sc = rtol * wp.max(wp.abs(y0), wp.abs(y1)) + vec3(atol, atol, atol)
        q5 = wp.cw_div(e5, sc)
        q3 = wp.cw_div(e3, sc)
        return vec2(wp.dot(q5, q5), wp.dot(q3, q3))

    _generated[key] = error_terms
    return error_terms


def make_fused_stage(ev, rows: tuple, e5: tuple, e3: tuple):
    """Stage s (1 .. 12) of a DOP853 step, fused (ev: a kernels.stepper.Evaluation): the fused
    derivative k_s = [v, F'/m] at stage s's argument and time clock[0] (the same code as
    make_derivative_kernel's), then per particle the combination of the next argument, y + h[0]
    sum_j a_{s+1,j} k_j (rk_stage's sum and order, generated by :func:`generated_sums` from the
    tableau's non-zero pattern ``rows``, ``e5``, ``e3``; with s = 11 the solution y1 and its error
    terms, dop853_error's). One thread per particle i: vectors i (x) and n + i (v) of the state."""
    S, vec3, scalar = ev.comp.struct, ev.vec3, ev.scalar
    derivative = ev.derivative
    vec2 = wp.vec2d if scalar is wp.float64 else wp.vec2f
    combination = generated_sums(vec3, scalar, rows, e5, e3)[0]

    error_terms = fused_error_terms(vec3, scalar, rows, e5, e3)

    @wp.kernel(module="unique", module_options=stepper.KERNEL_OPTIONS)
    def dop853_stage(
        # Model:
        F: S,
        mass: wp.array(dtype=scalar),
        inv_mass: wp.array(dtype=scalar),
        free: wp.array(dtype=scalar),
        a: wp.array2d(dtype=scalar),
        e: wp.array2d(dtype=scalar),
        # The stage and the FSAL row:
        s: int,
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
        w_out: wp.array(dtype=vec2),
    ):
        i = wp.tid()
        n = arg_x.shape[0]
        kx, kv = derivative(F, i, arg_x, arg_v, mass, inv_mass, free, scalar(clock[0]), ext, acc)
        k[stage_row(s, r0), i] = kx
        k[stage_row(s, r0), n + i] = kv
        if s == 12:
            return
        row = s + 1
        sx = combination(a, k, r0, i, row)
        sv = combination(a, k, r0, n + i, row)
        hs = h[0]
        x1 = y[i] + hs * sx
        v1 = y[n + i] + hs * sv
        out[i] = x1
        out[n + i] = v1
        if row == 12:
            w_out[i] = error_terms(e, k, r0, i, y[i], x1, atol, rtol)
            w_out[n + i] = error_terms(e, k, r0, n + i, y[n + i], v1, atol, rtol)

    return dop853_stage
