"""Kernels of the modified PCG (particledyn/solvers/cg.py): conjugate gradients on vec3 arrays with
Baraff & Witkin's filter S and a 3x3 block-Jacobi preconditioner P, every scalar on the device.

The filter S (``free``: 1 for a free particle, 0 for a nailed one) zeroes the nailed rows of every
residual, so iterates stay in the free subspace: the product is filtered (q = S A p), and P, stored
as the upper triangle of each symmetric 3x3 block (24 B a particle in float32 instead of 36), is 0
on a nailed row. One iteration, as the driver launches it (the product q = S A p is the caller's: a
reference launch sequence or a scene's fused kernel):

    product:    q = A p;  partial sums of p . q
    alpha:      alpha = (r . z) / (p . q)          (stops if p . q <= 0: A is not definite)
    update:     r -= alpha q;  z = P r;  partial sums of r . z, r . r
    beta:       beta = (r . z)_new / (r . z);  converged if r . r <= tol^2 |S b|^2
    direction:  dv += alpha p;  p = z + beta p     (dv also after the last iteration's update)

The solution's update dv += alpha p is the direction kernel's, which reads p anyway, not the
update's (12 B a particle fewer per iteration): ``flags[PENDING]``, set by the update that ran and
cleared by the next alpha (and by start), tells it that this iteration's update ran, so the last
iteration's term is added once, also where beta has just stopped the solve.

Dot products are a deterministic two-level reduction, never float atomics: each block of
``BLOCK`` particles writes its partial sum (a tile reduction in a fixed order; on the CPU, whose
launches run one thread per block, each particle is its own block), then a one-block kernel sums
the partials, each thread a fixed strided subset, then the block in a fixed order. Once
``flags[DONE]`` is set every kernel does nothing, so iterations after convergence are free of
effect, and ``cond[0]`` (1 while running) drives a CUDA graph's conditional while node.

The kernels are made per (precision, device kind) by :func:`make_pcg_kernels`.
"""

from types import SimpleNamespace
from typing import Any

import warp as wp

from .. import fused  # (the fused kernels' shared pieces)
from ..modules import made_once, one_module

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# indices into scal
RZ = 0      # r . z
PQ = 1      # p . A p
RR = 2      # r . r
TOL2 = 3    # tol^2 |S b|^2
RR0 = 4     # |S b|^2
ALPHA = 5
BETA = 6
SCALAR_COUNT = 7
# indices into flags
ITER = 0
DONE = 1
PENDING = 2    # 1 from an update that ran until the next alpha: its dv += alpha p is still to add
FLAG_COUNT = 3
# values of flags[DONE]
RUNNING = 0
CONVERGED = 1
BROKE_DOWN = 2    # p . A p <= 0 or not finite
MAX_ITER = 3      # max_iter iterations without converging

#: Particles per block of the partial sums on CUDA (the launch's block_dim).
BLOCK = 256
#: Threads of the one-block kernels that sum the partials on CUDA.
REDUCE_BLOCK = 256

#: Module options of the PCG kernels (a precision's in one module: :func:`pcg_kernels`).
KERNEL_OPTIONS = fused.KERNEL_OPTIONS


# count += 1;  cond = count < target   (a probe of graph while loops: particledyn/solvers/cg.py)
@wp.kernel
def count_to(
    target: int,
    # out:
    count: wp.array(dtype=wp.int32),
    cond: wp.array(dtype=wp.int32),
):
    count[0] = count[0] + 1
    cond[0] = 0
    if count[0] < target:
        cond[0] = 1


# The upper triangle (a_xx, a_xy, a_xz, a_yy, a_yz, a_zz) of a 3x3 matrix a (symmetric: all of it)
@wp.func
def upper_triangle(a: Any):
    return wp.vector(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])


# a r for the symmetric a of upper triangle s: row by row, the terms in column order (as mat33 * vec3)
@wp.func
def symmetric_times(s: Any, r: Any):
    return type(r)(s[0] * r[0] + s[1] * r[1] + s[2] * r[2],
                   s[1] * r[0] + s[3] * r[1] + s[4] * r[2],
                   s[2] * r[0] + s[4] * r[1] + s[5] * r[2])


#: The names of the PCG's per-particle vec3 arrays: the right-hand side, the direction and its product,
#: the residual and its preconditioned form, and the outputs (the solution, the product, the residual,
#: its preconditioned form, the direction).
PCG_VECTORS = ("b", "p", "q", "r", "z", "dv_out", "q_out", "r_out", "z_out", "p_out")


def pcg_arg_types(scalar, vec3, sym33) -> dict:
    """The vocabulary of the PCG kernels (kernels/signatures.py's ``named``), which the fused implicit
    kernels share: ``n`` the particle count; ``free``; ``pinv`` the block-Jacobi inverse; the vec3
    arrays of PCG_VECTORS; ``rz_part``, ``rr_part``, ``pq_part`` the dot products' partial sums;
    ``scal`` and ``flags`` one solve's scalars and flags; ``cond`` the loop's condition; ``blowup`` the
    watchdog's flag; ``tol``; ``max_iter``."""
    return {"n": int, "free": wp.array(dtype=scalar), "pinv": wp.array(dtype=sym33),
            **dict.fromkeys(PCG_VECTORS, wp.array(dtype=vec3)),
            **dict.fromkeys(("rz_part", "rr_part", "pq_part", "scal"), wp.array(dtype=scalar)),
            **dict.fromkeys(("flags", "cond", "blowup"), wp.array(dtype=wp.int32)), "tol": scalar, "max_iter": int}


def make_pcg_kernels(precision, cpu: bool) -> SimpleNamespace:
    """The PCG kernels and the functions the fused kernels share with them, for one precision and
    device kind (``cpu``: one thread per block).

    Returns:
        A namespace with the functions ``partial_sum``, ``block_total``, ``filter_init``, the residual's
        stores ``store_start`` and partial sums ``residual_sums``, one solve's
        steps ``start_solve``, ``alpha_step``, ``update_at``, ``beta_step``, ``direction_at`` (on its
        own arrays: a batch's kernels pass each world's rows) and the kernels ``init``, ``dot``,
        ``start``, ``alpha``, ``update``, ``beta``, ``direction``.
    """
    scalar, vec3, sym33 = precision.scalar, precision.vec3, precision.sym33
    arg_types = pcg_arg_types(scalar, vec3, sym33)
    block, reduce_block = (1, 1) if cpu else (BLOCK, REDUCE_BLOCK)

    # partials[i / block] = sum over particle i's block of value   (a fixed-order tile reduction)
    @wp.func
    def partial_sum(value: scalar, i: int, partials: wp.array(dtype=scalar)):
        if wp.static(cpu):
            partials[i] = value
        else:
            wp.tile_store(partials, wp.tile_sum(wp.tile(value)), offset=i // wp.static(block))

    # total = sum of partials: thread t sums partials t, t + B, ... in order, then the block in order
    @wp.func
    def block_total(t: int, partials: wp.array(dtype=scalar)):
        s = scalar(0.0)
        for k in range(t, partials.shape[0], wp.static(reduce_block)):
            s = s + partials[k]
        if wp.static(cpu):
            return s
        else:
            return wp.tile_sum(wp.tile(s))[0]

    # r = S b,  z = P r
    @wp.func
    def filter_init(free: scalar, pinv: sym33, b: vec3):
        r = vec3()
        if free != scalar(0.0):
            r = b
        return r, symmetric_times(pinv, r)

    # r_i = r, z_i = z stored;  returns (r . z, r . r), particle i's shares of the partial sums
    @wp.func
    def store_residual(i: int, r: vec3, z: vec3, r_out: wp.array(dtype=vec3), z_out: wp.array(dtype=vec3)):
        r_out[i] = r
        z_out[i] = z
        return wp.dot(r, z), wp.dot(r, r)

    # dv_i = 0, r_i = r, z_i = z, p_i = z (the solve's start at particle i);  returns (r . z, r . r)
    @wp.func
    def store_start(i: int, r: vec3, z: vec3, dv_out: wp.array(dtype=vec3), r_out: wp.array(dtype=vec3),
                    z_out: wp.array(dtype=vec3), p_out: wp.array(dtype=vec3)):
        dv_out[i] = vec3()
        r_out[i] = r
        z_out[i] = z
        p_out[i] = z
        return wp.dot(r, z), wp.dot(r, r)

    # the partial sums of r . z and r . r at index part (every thread of a block takes part: 0 past the
    # last particle)
    @wp.func
    def residual_sums(rz: scalar, rr: scalar, part: int, rz_part: wp.array(dtype=scalar),
                      rr_part: wp.array(dtype=scalar)):
        partial_sum(rz, part, rz_part)
        partial_sum(rr, part, rr_part)

    # r = S b, z = P r, p = z, dv = 0;  partial sums of r . z and r . r
    @fused.typed_kernel(arg_types)
    def init(
        n,
        # Model:
        free,
        # State in:
        pinv, b,
        # out:
        dv_out, r_out, z_out, p_out, rz_part, rr_part,
    ):
        i = wp.tid()
        rz = scalar(0.0)
        rr = scalar(0.0)
        if i < n:
            r, z = filter_init(free[i], pinv[i], b[i])
            rz, rr = store_start(i, r, z, dv_out, r_out, z_out, p_out)
        residual_sums(rz, rr, i, rz_part, rr_part)

    # q = S q (the filter);  partial sums of p . q   (the end of a product computed by separate launches)
    @fused.typed_kernel(arg_types)
    def dot(
        n,
        # Model:
        free, p,
        # out:
        q, pq_part,
    ):
        i = wp.tid()
        pq = scalar(0.0)
        if i < n:
            if free[i] != scalar(0.0):
                pq = wp.dot(p[i], q[i])
            else:
                q[i] = vec3()
        partial_sum(pq, i, pq_part)

    # One solve's scalar steps and vector updates, as functions of its own arrays (the kernels below
    # pass a solo solve's, a batch's kernels each world's rows): t is the thread of the one-block
    # reduction, i the particle, part its partial sums' index (i alone, or w blocks + i in a batch).

    # rz = r . z,  rr0 = r . r,  tol2 = tol^2 rr0;  done if rr0 <= tol2
    @wp.func
    def start_solve(t: int, tol: scalar, rz_part: wp.array(dtype=scalar), rr_part: wp.array(dtype=scalar),
                    scal: wp.array(dtype=scalar), flags: wp.array(dtype=wp.int32)):
        rz = block_total(t, rz_part)
        rr = block_total(t, rr_part)
        if t == 0:
            scal[RZ] = rz
            scal[RR] = rr
            scal[RR0] = rr
            scal[TOL2] = tol * tol * rr
            flags[ITER] = 0
            flags[DONE] = RUNNING
            flags[PENDING] = 0
            if rr <= tol * tol * rr:
                flags[DONE] = CONVERGED
        return 0

    # alpha = (r . z) / (p . q), or stop if p . q <= 0 or not finite (A is not positive definite)
    @wp.func
    def alpha_step(t: int, pq_part: wp.array(dtype=scalar), scal: wp.array(dtype=scalar),
                   flags: wp.array(dtype=wp.int32)):
        if t == 0:
            flags[PENDING] = 0  # (the last iteration's direction has run)
        if flags[DONE] != RUNNING:
            return 0
        pq = block_total(t, pq_part)
        if t == 0:
            scal[PQ] = pq
            if pq > scalar(0.0) and wp.isfinite(pq):
                scal[ALPHA] = scal[RZ] / pq
            else:
                flags[DONE] = BROKE_DOWN
        return 0

    # r -= alpha q,  z = P r;  partial sums of r . z and r . r;  pending: dv += alpha p
    @wp.func
    def update_at(i: int, part: int, n: int, scal: wp.array(dtype=scalar), flags: wp.array(dtype=wp.int32),
                  pinv: wp.array(dtype=sym33), q: wp.array(dtype=vec3), r_out: wp.array(dtype=vec3),
                  z_out: wp.array(dtype=vec3), rz_part: wp.array(dtype=scalar), rr_part: wp.array(dtype=scalar)):
        if flags[DONE] != RUNNING:
            return 0
        if i == 0:
            flags[PENDING] = 1
        rz = scalar(0.0)
        rr = scalar(0.0)
        if i < n:
            r = r_out[i] - scal[ALPHA] * q[i]
            rz, rr = store_residual(i, r, symmetric_times(pinv[i], r), r_out, z_out)
        residual_sums(rz, rr, part, rz_part, rr_part)
        return 0

    # beta = (r . z)_new / (r . z);  one more iteration;  converged if r . r <= tol2, else give up at
    # max_iter
    @wp.func
    def beta_step(t: int, max_iter: int, rz_part: wp.array(dtype=scalar), rr_part: wp.array(dtype=scalar),
                  scal: wp.array(dtype=scalar), flags: wp.array(dtype=wp.int32)):
        if flags[DONE] != RUNNING:
            return 0
        rz = block_total(t, rz_part)
        rr = block_total(t, rr_part)
        if t == 0:
            count = flags[ITER] + 1
            flags[ITER] = count
            scal[BETA] = rz / scal[RZ]
            scal[RZ] = rz
            scal[RR] = rr
            if rr <= scal[TOL2]:
                flags[DONE] = CONVERGED
            elif count >= max_iter:
                flags[DONE] = MAX_ITER
        return 0

    # dv += alpha p (after an update that ran);  p = z + beta p (if the solve goes on)
    @wp.func
    def direction_at(i: int, n: int, scal: wp.array(dtype=scalar), flags: wp.array(dtype=wp.int32),
                     z: wp.array(dtype=vec3), dv_out: wp.array(dtype=vec3), p_out: wp.array(dtype=vec3)):
        if flags[PENDING] == 0 or i >= n:
            return 0
        p = p_out[i]
        dv_out[i] = dv_out[i] + scal[ALPHA] * p
        if flags[DONE] == RUNNING:
            p_out[i] = z[i] + scal[BETA] * p
        return 0

    # cond = 1 while the solve runs, else 0   (thread 0: the graph loop's condition)
    @wp.func
    def loop_condition(t: int, flags: wp.array(dtype=wp.int32), cond: wp.array(dtype=wp.int32)):
        if t == 0:
            cond[0] = int(flags[DONE] == RUNNING)
        return 0

    # start_solve;  nothing after a blow-up
    @fused.typed_kernel(arg_types)
    def start(
        tol, blowup, rz_part, rr_part,
        # out:
        scal, flags, cond,
    ):
        t = wp.tid()
        if blowup[0] != fused.NO_BLOWUP:  # an earlier step blew up: keep its solve for the report
            if t == 0:
                cond[0] = 0
            return
        start_solve(t, tol, rz_part, rr_part, scal, flags)
        loop_condition(t, flags, cond)

    # alpha_step (the loop stops where it stops the solve)
    @fused.typed_kernel(arg_types)
    def alpha(
        pq_part,
        # out:
        scal, flags, cond,
    ):
        t = wp.tid()
        alpha_step(t, pq_part, scal, flags)
        if t == 0:
            if flags[DONE] != RUNNING:
                cond[0] = 0

    # update_at   (q = S A p and P filtered: a nailed row stays r = z = 0 without reading the filter)
    @fused.typed_kernel(arg_types)
    def update(
        n, scal, flags,
        # State in:
        pinv, q,
        # out:
        r_out, z_out, rz_part, rr_part,
    ):
        i = wp.tid()
        update_at(i, i, n, scal, flags, pinv, q, r_out, z_out, rz_part, rr_part)

    # beta_step (the loop stops with the solve)
    @fused.typed_kernel(arg_types)
    def beta(
        max_iter, rz_part, rr_part,
        # out:
        scal, flags, cond,
    ):
        t = wp.tid()
        if flags[DONE] != RUNNING:
            return
        beta_step(t, max_iter, rz_part, rr_part, scal, flags)
        loop_condition(t, flags, cond)

    # direction_at
    @fused.typed_kernel(arg_types)
    def direction(
        n, scal, flags, z,
        # out:
        dv_out, p_out,
    ):
        i = wp.tid()
        direction_at(i, n, scal, flags, z, dv_out, p_out)

    return SimpleNamespace(partial_sum=partial_sum, block_total=block_total, filter_init=filter_init,
                           store_start=store_start, residual_sums=residual_sums, init=init,
                           dot=dot, sym33=sym33, start=start, alpha=alpha, update=update, beta=beta, direction=direction,
                           start_solve=start_solve, alpha_step=alpha_step, update_at=update_at, beta_step=beta_step,
                           direction_at=direction_at, block=block, reduce_block=reduce_block, arg_types=arg_types)


def pcg_kernels(precision, cpu: bool) -> SimpleNamespace:
    """:func:`make_pcg_kernels`, made once per (precision, device kind), in one module."""
    key = (precision.name, bool(cpu))
    with one_module("pcg", key):
        return made_once(key, lambda: make_pcg_kernels(precision, bool(cpu)))
