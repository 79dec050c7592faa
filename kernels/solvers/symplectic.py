"""Kernels of the symplectic solvers (particledyn/solvers/symplectic.py): kick and drift on the v and x
halves of a flat state."""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# kick: v += h vdot
@wp.kernel
def kick(
    vdot: wp.array(dtype=Any),
    h: Any,
    # out:
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    v_out[i] = v_out[i] + h * vdot[i]


# drift: x += h v   (nailed particles have v = 0 and stay exactly put)
@wp.kernel
def drift(
    v: wp.array(dtype=Any),
    h: Any,
    # out:
    x_out: wp.array(dtype=Any),
):
    i = wp.tid()
    x_out[i] = x_out[i] + h * v[i]


# Symplectic Euler, both halves in one pass: v += h vdot; x += h v   (on the flat x and v halves)
@wp.kernel
def kick_drift(
    vdot: wp.array(dtype=Any),
    h: Any,
    # out:
    x_out: wp.array(dtype=Any),
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    v1 = v_out[i] + h * vdot[i]
    v_out[i] = v1
    x_out[i] = x_out[i] + h * v1
