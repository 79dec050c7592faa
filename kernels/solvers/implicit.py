"""Kernels of Baraff & Witkin's linearized backward Euler step (the pieces around the CG solve).

System: (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0);  v1 = v0 + dv;  x1 = x0 + h v1.
The force objects add their own Jacobian products and diagonal blocks; these kernels add the
mass term, build the right-hand side and the block-Jacobi preconditioner, and apply the update.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# q_i = m_i p_i   (the mass term of the system matrix)
@wp.kernel
def mass_product(
    # Model:
    mass: wp.array(dtype=Any),
    # State in:
    p: wp.array(dtype=Any),
    # out:
    q_out: wp.array(dtype=Any),
):
    i = wp.tid()
    q_out[i] = mass[i] * p[i]


# b_i = h f_i   (the forces' products then add h^2 df/dx v0)
@wp.kernel
def scaled_forces(
    # State in:
    f: wp.array(dtype=Any),
    h: Any,
    # out:
    b_out: wp.array(dtype=Any),
):
    i = wp.tid()
    b_out[i] = h * f[i]


# P_i = (m_i I + D_i)^-1 for free particles, 0 for nailed ones  (D_i: the forces' diagonal blocks)
@wp.kernel
def block_jacobi(
    # Model:
    mass: wp.array(dtype=Any),
    free: wp.array(dtype=Any),
    # State in:
    diag: wp.array(dtype=Any),
    # out:
    pinv_out: wp.array(dtype=Any),
):
    i = wp.tid()
    m = mass[i]
    a = diag[i] + wp.diag(wp.vector(m, m, m))
    if free[i] > type(m)(0.0):
        pinv_out[i] = wp.inverse(a)
    else:
        pinv_out[i] = type(a)()


# v1 = v0 + dv;  x1 = x0 + h v1   (nailed particles: dv = 0, v0 = 0)
@wp.kernel
def implicit_update(
    dv: wp.array(dtype=Any),
    h: Any,
    # out:
    x_out: wp.array(dtype=Any),
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    v1 = v_out[i] + dv[i]
    v_out[i] = v1
    x_out[i] = x_out[i] + h * v1
