"""Viscous drag kernels (Witkin: f_drag = -k_drag v)."""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Fast-path particle term: f_i = -k_drag v_i
@wp.func
def drag_term(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    return -k_drag[0] * vi


# Reference "accumulate" kernel: f_i += -k_drag v_i
@wp.kernel
def drag_forces(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    zero = type(k_drag[0])(0.0)  # m: the drag term does not use it
    f_out[i] = f_out[i] + drag_term(k_drag, i, x, v, x[i], v[i], zero, t)


# --- Jacobians (for implicit solvers): df/dv = -k_drag I, df/dx = 0 ------------------------------
# The terms (fast-path functions of kind "jacobian_product" / "jacobian_diagonal") and the
# reference kernels below share them; Wind uses them too (linear air drag, k_drag = c).


# Jacobian product term: (kx df/dx + kv df/dv) p_i = -(kv k_drag) p_i
@wp.func
def drag_jacobian_product(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
):
    return -(kv * k_drag[0]) * pi


# Jacobian diagonal term: -(kv k_drag) I
@wp.func
def drag_jacobian_diagonal(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    kx: Any,
    kv: Any,
):
    c = -(kv * k_drag[0])
    return wp.diag(type(xi)(c, c, c))


# Reference kernel: out_i += drag_jacobian_product(i)
@wp.kernel
def drag_jacobian_products(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    out[i] = out[i] + drag_jacobian_product(k_drag, i, x, v, p, x[i], v[i], p[i], kx, kv)


# Reference kernel: diag_i += drag_jacobian_diagonal(i)
@wp.kernel
def drag_jacobian_diagonals(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    diag_out: wp.array(dtype=Any),
):
    i = wp.tid()
    diag_out[i] = diag_out[i] + drag_jacobian_diagonal(k_drag, i, x, v, x[i], v[i], kx, kv)
