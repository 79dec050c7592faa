"""Viscous drag kernels (Witkin: f_drag = -k_drag v)."""

from typing import Any

import warp as wp

from ..signatures import DIAGONAL_STATE, PARTICLE_STATE, PRODUCT_STATE, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


#: The model of the drag terms: k_drag [kg/s], one value.
DRAG = {"k_drag": wp.array(dtype=Any)}


# Fast-path particle term: f_i = -k_drag v_i
@wp.func
@signature(model=DRAG, state=PARTICLE_STATE)
def drag_term(k_drag, i, x, v, xi, vi, m, t):
    return -k_drag[0] * vi


# --- Jacobians (for implicit solvers): df/dv = -k_drag I, df/dx = 0 ------------------------------
# The terms (functions of kind "jacobian_product" / "jacobian_diagonal") serve the fast path and the
# reference kernels generated from them; Wind uses them too (linear air drag, k_drag = c).


# Jacobian product term: (kx df/dx + kv df/dv) p_i = -(kv k_drag) p_i
@wp.func
@signature(model=DRAG, state=PRODUCT_STATE)
def drag_jacobian_product(k_drag, i, x, v, p, xi, vi, pi, kx, kv):
    return -(kv * k_drag[0]) * pi


# Jacobian diagonal term: -(kv k_drag) I
@wp.func
@signature(model=DRAG, state=DIAGONAL_STATE)
def drag_jacobian_diagonal(k_drag, i, x, v, xi, vi, kx, kv):
    c = -(kv * k_drag[0])
    return wp.diag(type(xi)(c, c, c))

