"""Preconditioned conjugate gradients on vec3 arrays, with a filter and 3x3 block-Jacobi blocks.

The "modified PCG" of Baraff & Witkin: the filter S (``free``: 1 for a free particle, 0 for a
nailed one) projects every residual, so iterates stay in the free subspace. Scalars live on the
device (``scal``, indices below) and the iteration's state in ``flags``, so a run of iterations
needs no host synchronization; once ``flags[DONE]`` is set, further iterations do nothing.
Dot products are computed by ``wp.utils.array_inner`` (a fixed-order reduction, deterministic).
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# indices into scal
RZ = 0      # r . z
PQ = 1      # p . A p
RZ_NEW = 2  # r . z after the update
RR = 3      # r . r
TOL2 = 4    # (tol |b|)^2
RR0 = 5     # |b|^2
ALPHA = 6
BETA = 7
SCALAR_COUNT = 8
# indices into flags
ITER = 0
DONE = 1    # 0 running, 1 converged, 2 broke down (p . A p <= 0 or not finite)


# r = S b,  z = P r,  p = z,  x = 0
@wp.kernel
def cg_init(
    b: wp.array(dtype=Any),
    free: wp.array(dtype=Any),
    pinv: wp.array(dtype=Any),
    # out:
    x_out: wp.array(dtype=Any),
    r_out: wp.array(dtype=Any),
    z_out: wp.array(dtype=Any),
    p_out: wp.array(dtype=Any),
):
    i = wp.tid()
    r = free[i] * b[i]
    z = pinv[i] * r
    x_out[i] = type(r)()
    r_out[i] = r
    z_out[i] = z
    p_out[i] = z


# tol2 = tol^2 |r0|^2;  done = |r0|^2 <= tol2
@wp.kernel
def cg_start(
    tol: Any,
    # out:
    scal_out: wp.array(dtype=Any),
    flags_out: wp.array(dtype=wp.int32),
):
    rr = scal_out[RR]
    scal_out[RR0] = rr
    scal_out[TOL2] = tol * tol * rr
    flags_out[ITER] = 0
    flags_out[DONE] = 0
    if rr <= tol * tol * rr:
        flags_out[DONE] = 1


# alpha = (r . z) / (p . A p), or stop if p . A p <= 0 (the matrix is not positive definite)
@wp.kernel
def cg_alpha(
    # out:
    scal_out: wp.array(dtype=Any),
    flags_out: wp.array(dtype=wp.int32),
):
    if flags_out[DONE] != 0:
        return
    pq = scal_out[PQ]
    if not (pq > type(pq)(0.0)) or not wp.isfinite(pq):
        flags_out[DONE] = 2
        return
    scal_out[ALPHA] = scal_out[RZ] / pq


# x += alpha p,  r -= alpha S q,  z = P r
@wp.kernel
def cg_update(
    scal: wp.array(dtype=Any),
    flags: wp.array(dtype=wp.int32),
    free: wp.array(dtype=Any),
    pinv: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
    # out:
    x_out: wp.array(dtype=Any),
    r_out: wp.array(dtype=Any),
    z_out: wp.array(dtype=Any),
):
    i = wp.tid()
    if flags[DONE] != 0:
        return
    alpha = scal[ALPHA]
    x_out[i] = x_out[i] + alpha * p[i]
    r = r_out[i] - (alpha * free[i]) * q[i]
    r_out[i] = r
    z_out[i] = pinv[i] * r


# beta = (r . z)_new / (r . z);  one more iteration done;  converged if r . r <= tol2
@wp.kernel
def cg_beta(
    # out:
    scal_out: wp.array(dtype=Any),
    flags_out: wp.array(dtype=wp.int32),
):
    if flags_out[DONE] != 0:
        return
    flags_out[ITER] = flags_out[ITER] + 1
    scal_out[BETA] = scal_out[RZ_NEW] / scal_out[RZ]
    scal_out[RZ] = scal_out[RZ_NEW]
    if scal_out[RR] <= scal_out[TOL2]:
        flags_out[DONE] = 1


# p = z + beta p
@wp.kernel
def cg_direction(
    scal: wp.array(dtype=Any),
    flags: wp.array(dtype=wp.int32),
    z: wp.array(dtype=Any),
    # out:
    p_out: wp.array(dtype=Any),
):
    i = wp.tid()
    if flags[DONE] != 0:
        return
    p_out[i] = z[i] + scal[BETA] * p_out[i]
