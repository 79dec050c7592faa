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


# --- Jacobians (for implicit solvers): df/dv = -k_drag I, df/dx = 0 ------------------------------
# The terms (functions of kind "jacobian_product" / "jacobian_diagonal") serve the fast path and the
# reference kernels generated from them; Wind uses them too (linear air drag, k_drag = c).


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

