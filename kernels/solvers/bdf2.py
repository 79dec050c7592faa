"""Kernels of the linearized BDF2 step (particledyn/solvers/bdf2.py).

BDF2 on x' = v, M v' = f(x, v), with b = 2h/3, the predictors xh = (4 x0 - x_1) / 3 and
vh = (4 v0 - v_1) / 3 (x_1, v_1: the state a step before), and f linearized at (x0, v0):

    (M - b df/dv - b^2 df/dx) dv = M (vh - v0) + b f0 + b df/dx (xh - x0 + b v0);
    v1 = v0 + dv;  x1 = xh + b v1

the implicit Euler system with h -> b (the same matrix and solve). Nailed particles stay exactly
where they are.
"""

from typing import Any

import warp as wp

from ..signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# The predictor (4 y0 - y_1) / 3 of a state component y0 whose value a step before was y_1 (beta: a scalar
# of the precision, for the literals)
@wp.func
def predictor(y0: Any, y_1: Any, beta: Any):
    return (type(beta)(4.0) * y0 - y_1) * (type(beta)(1.0) / type(beta)(3.0))


# b_i = m_i ((4 v0 - v_1)/3 - v0) + beta m_i a_i;  w_i = (4 x0 - x_1)/3 - x0 + beta v0 (0 if nailed)
@wp.kernel
@named(REFERENCE)
def bdf2_rhs(
    # Model:
    mass, free,
    # State in:
    x0, v0, x_1, v_1,
    a: wp.array(dtype=Any),
    beta,
    # out:
    b_out, w_out,
):
    i = wp.tid()
    m = mass[i]
    vi = v0[i]
    b_out[i] = m * (predictor(vi, v_1[i], beta) - vi) + beta * (m * a[i])
    w = type(vi)()
    if free[i] != type(beta)(0.0):
        w = predictor(x0[i], x_1[i], beta) - x0[i] + beta * vi
    w_out[i] = w


# v1 = v0 + dv;  x1 = (4 x0 - x_1)/3 + beta v1   (nailed: unchanged)
@wp.kernel
@named(REFERENCE)
def bdf2_update(
    # Model:
    free,
    # State in:
    x_1, dv, beta,
    # out:
    x_out, v_out,
):
    i = wp.tid()
    if free[i] == type(beta)(0.0):
        return
    v1 = v_out[i] + dv[i]
    v_out[i] = v1
    x_out[i] = predictor(x_out[i], x_1[i], beta) + beta * v1
