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


# Jacobian product (implicit solvers): out_i += kv (df/dv) p_i = -kv k_drag p_i  (df/dx = 0)
@wp.kernel
def drag_jacobian_product(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    p: wp.array(dtype=Any),
    kv: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    out[i] = out[i] - (kv * k_drag[0]) * p[i]


# Jacobian diagonal blocks: out_i += -kv k_drag I
@wp.kernel
def drag_jacobian_diagonal(
    # Model:
    k_drag: wp.array(dtype=Any),
    kv: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    c = -kv * k_drag[0]
    out[i] = out[i] + wp.diag(wp.vector(c, c, c))
