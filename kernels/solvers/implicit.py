"""Kernels of Baraff & Witkin's linearized backward Euler step (particledyn/solvers/implicit.py).

System: (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0);  v1 = v0 + dv;  x1 = x0 + h v1, solved
by the modified PCG (kernels/solvers/cg.py). The forces' Jacobian terms supply df/dx and df/dv;
these kernels add the mass term, build the right-hand side and the block-Jacobi preconditioner,
and apply the update: the reference kernels one idea each, the fused kernels (the fast path) one
launch per phase of the step, calling the same functions, so both compute the same bits where
the arithmetic is the same.
"""

from typing import Any

import warp as wp

from .. import fused  # (the fused kernels' shared pieces)
from ..signatures import REFERENCE, named
from .cg import CONVERGED, DONE, ITER, RUNNING, upper_triangle

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# P_i = (m_i I + D_i)^-1 for a free particle, 0 for a nailed one  (D_i: the Jacobians' diagonal block,
# symmetric), as its upper triangle
@wp.func
def block_jacobi_at(m: Any, free: Any, d: Any):
    a = d + wp.diag(wp.vector(m, m, m))
    if free == type(m)(0.0):
        a = type(a)()
    else:
        a = wp.inverse(a)
    return upper_triangle(a)


# the acceleration the step applied, for the colliders' response: a_step = (a0 - a) + dv / h
# (a0: the applied forces' f/m, a: with the contact force; dv / h: what the implicit solve applied)
@wp.func
def step_acceleration(contact_share: Any, dv: Any, h: Any):
    return contact_share + dv / h


# --- reference kernels (the Witkin path) -----------------------------------------------------------


# q_i = h (m_i p_i): with h = 1 the mass term of the system matrix, M p (1 (m p) = m p exactly; the
# Jacobian product then adds the rest); with p = a = f/m and h the step, the right-hand side's h M a (the
# Jacobian product then adds h^2 df/dx v0)
@wp.kernel
@named(REFERENCE)
def mass_product(
    # Model:
    mass,
    # State in:
    p, h,
    # out:
    q_out,
):
    i = wp.tid()
    q_out[i] = h * (mass[i] * p[i])


# P_i = block_jacobi_at(m_i, free_i, D_i)
@wp.kernel
@named(REFERENCE)
def block_jacobi(
    # Model:
    mass, free,
    # State in:
    diag,
    # out:
    pinv_out,
):
    i = wp.tid()
    pinv_out[i] = block_jacobi_at(mass[i], free[i], diag[i])


# a0_i = step_acceleration(a0_i - a_i, dv_i, h)   (in place: the start of the step the colliders respond from)
@wp.kernel
@named(REFERENCE)
def response_acceleration(
    # State in:
    a: wp.array(dtype=Any),
    dv, h,
    # out:
    a0_out,
):
    i = wp.tid()
    a0_out[i] = step_acceleration(a0_out[i] - a[i], dv[i], h)


# (the update v1 = v0 + dv, x1 = x0 + h v1: symplectic.kick_drift with kv = 1)


# --- fused kernels (the fast path): factories over the scene's Evaluation (kernels/fused.py), its
# Jacobian composition jac (particledyn/solvers/implicit.py: jac.struct, jac.product, jac.diagonal)
# and the PCG functions pcg (kernels/solvers/cg.py). One thread per particle, padded to whole blocks.


#: Blocks of 256 threads per SM that the CUDA float32 kernels of a step's start (prepare) and of the
#: CG product are compiled to fit (their __launch_bounds__, which caps the registers per thread at
#: 48). Capped so, the start (71 registers: 3 blocks) took 150.7 us instead of 177.3 and the product
#: (64: 4 blocks) 74.6 instead of 78.1 on an H100 at 1024 x 1024 (docs/performance.md). The float64
#: kernels (108-118 registers) keep the compiler's choice.
BLOCKS_PER_SM = 5


def launch_bounds(ev, pcg):
    """The __launch_bounds__ of the start and product kernels: None on the CPU and in float64."""
    return None if pcg.block == 1 or ev.scalar is not wp.float32 else (pcg.block, BLOCKS_PER_SM)


def world_product_diagonal(ev, jac):
    """``jac.product_diagonal`` with a world index after the struct: a batched composition's own (``J, w,
    i, ...``); for one system's (``J, i, ...``) a function that takes w and leaves it unused."""
    product_diagonal = jac.product_diagonal
    if ev.world:
        return product_diagonal
    J, vec3, scalar, mat33 = jac.struct, ev.vec3, ev.scalar, jac.mat33
    vectors = wp.array(dtype=vec3)

    # product_diagonal(J, i, ...) of world w (unused)
    @wp.func
    def product_diagonal_at(J: J, w: int, i: int, x: vectors, v: vectors, p: vectors, xi: vec3, vi: vec3, pi: vec3,
                            kx: scalar, kv: scalar, q0: vec3, dkx: scalar, dkv: scalar, d0: mat33):
        return product_diagonal(J, i, x, v, p, xi, vi, pi, kx, kv, q0, dkx, dkv, d0)

    return product_diagonal_at


def prepare_row_func(ev, jac, pcg):
    """The start of a step's per-row block for an evaluation ``ev``, solo (kernels/fused.py) or batched
    (kernels/batch.py; ``jac`` its Jacobian composition): the solo kernel calls it on the system's arrays
    (w = mrow = 0, unused), the batched kernel on world w's (mass row mrow; x, v, acc its rows, the rest
    [worlds, ...] arrays reached through ``ev.row``).

    Returns:
        ``prepare_row(F, J, w, mrow, i, mass, inv_mass, free, x, v, clock, ext, h, hh, acc, a0_out,
        pinv_out, dv_out, r_out, z_out, p_out) -> (r . z, r . r)`` (``@wp.func``).
    """
    J, vec3, scalar, mat33 = jac.struct, ev.vec3, ev.scalar, jac.mat33
    S, vectors, scalars = ev.comp.struct, wp.array(dtype=vec3), wp.array(dtype=scalar)
    applied, contact, discard, row = ev.world_applied, ev.world_contact, ev.discard, ev.row
    product_diagonal = world_product_diagonal(ev, jac)
    filter_init, store_start, sym33 = pcg.filter_init, pcg.store_start, pcg.sym33

    # row i (of world w): b = h m a + h^2 df/dx v0 (a = contact(f0)/m);  P_i = block_jacobi_at(m, free, D_i);
    # r = S b, z = P r (filter_init), p = z, dv = 0;  a0_out = f0/m - a for the colliders;  returns r . z, r . r
    # (a nailed row: r = z = 0, P = 0, its scatter sum dropped)
    @wp.func
    def prepare_row(F: S, jacobians: J, w: int, mrow: int, i: int, mass: Any, inv_mass: Any, free: scalars,
                    x: vectors, v: vectors, clock: Any, ext: Any, h: scalar, hh: scalar, acc: vectors, a0_out: Any,
                    pinv_out: Any, dv_out: Any, r_out: Any, z_out: Any, p_out: Any):
        r = vec3()
        z = vec3()
        pinv = sym33()
        if free[i] != scalar(0.0):  # nailed rows are filtered out: r = z = 0, P = 0
            xi = x[i]
            vi = v[i]
            m = row(mass, mrow)[i]
            c = row(clock, w)
            f0 = applied(F, w, i, x, v, m, scalar(c[0]), ext, acc)
            im = row(inv_mass, mrow)
            a = contact(F, w, i, xi, vi, f0, im[i], free[i], scalar(c[0])) * im[i]
            if wp.static(ev.has_respond):  # a0 - a: the finish adds dv / h (step_acceleration)
                a0 = row(a0_out, w)
                a0[i] = f0 * (im[i] * free[i]) - a
            b, d = product_diagonal(jacobians, w, i, x, v, v, xi, vi, vi, hh, scalar(0.0), h * (m * a), -hh, -h,
                                    mat33())
            pinv = block_jacobi_at(m, free[i], d)
            r, z = filter_init(free[i], pinv, b)
        else:
            discard(i, acc)
        P = row(pinv_out, w)
        P[i] = pinv
        return store_start(i, r, z, row(dv_out, w), row(r_out, w), row(z_out, w), row(p_out, w))

    return prepare_row


def make_implicit_prepare(ev, jac, pcg):
    """The start of a step in one launch: the forces f0 (and a0 - a for the colliders), b, the
    preconditioner, and the PCG's first residual with its partial sums (the per-row block of
    :func:`prepare_row_func`, shared with the batched kernel)."""
    scalar, sym33, residual_sums = ev.scalar, pcg.sym33, pcg.residual_sums
    prepare_row = prepare_row_func(ev, jac, pcg)

    # b = h m a + h^2 df/dx v0  (a = contact(f0)/m);  P = (M - h df/dv - h^2 df/dx)_ii^-1;
    # r = S b, z = P r, p = z, dv = 0;  partial sums of r . z, r . r
    @ev.kernel(pcg.arg_types, launch_bounds=launch_bounds(ev, pcg))
    def implicit_prepare(
        # Model:
        F, mass, inv_mass, free,
        jacobians: jac.struct,
        n,
        # State in:
        x, v, clock, ext, h, hh,
        # out:
        acc, flag, a0_out,
        pinv_out: wp.array(dtype=sym33),
        dv_out, r_out, z_out, p_out, rz_part, rr_part,
    ):
        i = wp.tid()
        if flag[0] != fused.NO_BLOWUP:  # an earlier step blew up: keep its solve for the report
            return
        rz = scalar(0.0)
        rr = scalar(0.0)
        if i < n:
            rz, rr = prepare_row(F, jacobians, 0, 0, i, mass, inv_mass, free, x, v, clock, ext, h, hh, acc, a0_out,
                                 pinv_out, dv_out, r_out, z_out, p_out)
        residual_sums(rz, rr, i, rz_part, rr_part)

    return implicit_prepare


def make_jacobian_scatter(ev, jac):
    """The pass of the Jacobian scatter terms (the CPU's: one thread runs the launch, each element
    computed once), before each product that reads their accumulators."""
    J, scatter = jac.struct, jac.scatter

    # acc += each scatter term's element e of (kx df/dx + kv df/dv) p   (nothing unless guard[0] == go)
    @ev.kernel()
    def jacobian_scatter(
        # Model:
        jacobians: J,
        guard: wp.array(dtype=wp.int32),
        go: int,
        # State in:
        x, v, p, kx, kv,
    ):
        e = wp.tid()
        if guard[0] != go:
            return
        scatter(jacobians, e, x, v, p, kx, kv)

    return jacobian_scatter


def make_implicit_product(ev, jac, pcg):
    """The PCG's matrix-free product in one launch: q = A p for every force with a Jacobian and the
    mass term together, and the partial sums of p . q."""
    J, vec3, scalar = jac.struct, ev.vec3, ev.scalar
    product, partial_sum = jac.product, pcg.partial_sum

    # q = M p - h df/dv p - h^2 df/dx p  (nailed rows: 0, filtered out);  partial sums of p . q
    @ev.kernel(pcg.arg_types, launch_bounds=launch_bounds(ev, pcg))
    def implicit_product(
        # Model:
        mass, free,
        jacobians: J,
        n,
        # State in:
        flags, x, v, p, kx, kv,
        # out:
        q_out, pq_part,
    ):
        i = wp.tid()
        if flags[DONE] != RUNNING:
            return
        pq = scalar(0.0)
        if i < n:
            q = vec3()
            if free[i] != scalar(0.0):
                pi = p[i]
                q = product(jacobians, i, x, v, p, x[i], v[i], pi, kx, kv, mass[i] * pi)
                pq = wp.dot(pi, q)
            q_out[i] = q
        partial_sum(pq, i, pq_part)

    return implicit_product


def make_implicit_finish(ev):
    """The end of a step in one launch: v1 = v0 + dv, x1 = x0 + h v1, the colliders' response and the
    watchdog; a solve that did not converge raises the watchdog flag (the host then reports it)."""
    vec3, scalar = ev.vec3, ev.scalar

    # v1 = v0 + dv;  x1 = x0 + h v1;  collisions (from the step's own acceleration);  watchdog;  iterations
    # (total_iterations: [0] the sum over the steps, [1] the most in one step)
    @ev.kernel()
    def implicit_finish(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_in, v_in, clock_in, a0,
        dv: wp.array(dtype=vec3),
        flags, h, dt, limit,
        # out:
        total_iterations: wp.array(dtype=wp.int64),
        flag, x_out, v_out, clock_out,
    ):
        i = wp.tid()
        if flag[0] != fused.NO_BLOWUP:
            return
        converged = flags[DONE] == CONVERGED
        if i == 0:
            step_iterations = wp.int64(flags[ITER])
            total_iterations[0] = total_iterations[0] + step_iterations
            if step_iterations > total_iterations[1]:  # the most in one step
                total_iterations[1] = step_iterations
            if converged:
                fused.advance_clock(clock_in, dt, clock_out)
            else:  # the step is not taken: the host finds the flag and raises ConvergenceError
                fused.raise_flag(flag, int(clock_in[1]), 0)
        if not converged:
            return
        xi = x_in[i]
        vi = v_in[i]
        if free[i] == scalar(0.0):  # nailed: exactly still
            x_out[i] = xi
            v_out[i] = vi
            return
        v1 = vi + dv[i]
        x1 = xi + h * v1
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, i, xi, vi, step_acceleration(a0[i], dv[i], h), x1, v1, free[i], h,
                             scalar(clock_in[0]))
        fused.store_checked(i, x1, v1, limit, clock_in, flag, x_out, v_out)

    return fused.responding(implicit_finish)
