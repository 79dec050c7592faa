"""Kernels of the explicit Runge-Kutta solvers (particledyn/solvers/explicit.py), on flat phase-space arrays."""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# out = a + h * b
@wp.kernel
def axpy(
    a: wp.array(dtype=Any),
    b: wp.array(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    out[i] = a[i] + h * b[i]


# RK4: out = y + h/6 (k1 + 2 k2 + 2 k3 + k4)
@wp.kernel
def rk4_combine(
    y: wp.array(dtype=Any),
    k1: wp.array(dtype=Any),
    k2: wp.array(dtype=Any),
    k3: wp.array(dtype=Any),
    k4: wp.array(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    two = type(h)(2.0)
    out[i] = y[i] + (h / type(h)(6.0)) * (k1[i] + two * k2[i] + two * k3[i] + k4[i])
