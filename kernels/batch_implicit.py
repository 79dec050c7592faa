"""Kernels of implicit Euler for batches of worlds (particledyn/batch_implicit.py): Baraff & Witkin's
linearized backward Euler, solved by a block-Jacobi PCG per world, every world in one launch.

Each world runs its own solve (its own alpha, beta, iteration count and convergence) on its rows of
the batch's arrays: vectors [worlds, particles] of vec3, scalars and flags [worlds, ...]. The
arithmetic is the solo fused step's (kernels/solvers/implicit.py) and the PCG's steps are the solo
solve's functions (kernels/solvers/cg.py: ``start_solve``, ``alpha_step``, ``update_at``,
``beta_step``, ``direction_at``) called on world w's rows, so world w gives the bits of the same
scene run alone.

The dot products are the solo two-level reduction, per world (no float atomics): the per-particle
kernels run ``threads`` threads a world (its particles padded to whole blocks of the PCG's block
size, as the solo launch), flat thread g = w threads + i, so each block holds one world's particles
in the solo order and writes its partial sum at g / block = w blocks + i / block; the reductions run
one block of ``reduce_block`` threads a world over its row of partials, as the solo one-block kernel.
On the CPU (one thread a block) the sums run in particle order, as the solo ones.

The loop condition ``cond[0]`` (a graph's while node, or the host's reads) is 1 while any world's
solve runs: the step's first kernel and each alpha clear it, each world's start and beta set it
again while that world goes on (the same value from every writer: no float atomics, no order).
"""

import warp as wp

from . import fused
from .solvers.cg import CONVERGED, DONE, ITER, RUNNING
from .solvers.implicit import launch_bounds, prepare_row_func, step_acceleration

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

NO_BLOWUP = fused.NO_BLOWUP
KERNEL_OPTIONS = fused.KERNEL_OPTIONS


# (world, thread within the world) of flat thread g, ``size`` threads a world
@wp.func
def world_thread(g: int, size: int):
    w = g // size
    return w, g - w * size


# cond = 1 if world w's solve runs (its thread t = 0; no world clears it: any world keeps the loop going)
@wp.func
def world_goes_on(t: int, w: int, flags: wp.array2d(dtype=wp.int32), cond: wp.array(dtype=wp.int32)):
    if t == 0:
        if flags[w, DONE] == RUNNING:
            cond[0] = 1
    return 0


def make_batch_implicit_kernels(ev, jac, pcg):
    """The batched implicit Euler step's kernels for one batched evaluation ``ev``
    (kernels/batch.py), batched Jacobian composition ``jac`` (``compose_jacobians(..., world=True)``)
    and PCG functions ``pcg`` (kernels/solvers/cg.py's ``pcg_kernels``).

    Returns:
        A dict of kernels: prepare, start, product, alpha, update, beta, direction, finish, scatter.
    """
    J, vec3, scalar = jac.struct, ev.vec3, ev.scalar
    product, jacobian_scatter = jac.product, jac.scatter
    partial_sum, sym33, residual_sums = pcg.partial_sum, pcg.sym33, pcg.residual_sums
    prepare_row = prepare_row_func(ev, jac, pcg)
    start_solve, alpha_step, update_at, beta_step, direction_at = (pcg.start_solve, pcg.alpha_step, pcg.update_at,
                                                                   pcg.beta_step, pcg.direction_at)
    reduce_block = pcg.reduce_block
    bounds = launch_bounds(ev, pcg)

    # world w: b = h m a + h^2 df/dx v0 (a = contact(f0)/m);  P = (M - h df/dv - h^2 df/dx)_ii^-1;
    # r = S b, z = P r, p = z, dv = 0;  partial sums of r . z, r . r   (the solo implicit_prepare)
    @ev.kernel(launch_bounds=bounds)
    def batch_implicit_prepare(
        # Model:
        F, mass, inv_mass, free,
        jacobians: J,
        n, threads,
        # State in:
        x_all, v_all,
        clock: wp.array2d(dtype=wp.float64),
        h_one, hh_one, h_world, hh_world,
        # out:
        acc_all, flag, cond, a0_out,
        pinv_out: wp.array2d(dtype=sym33),
        dv_out, r_out, z_out, p_out,
        rz_part: wp.array(dtype=scalar),
        rr_part: wp.array(dtype=scalar),
    ):
        g = wp.tid()
        w, i = world_thread(g, threads)
        if g == 0:
            cond[0] = 0
        if flag[w, 0] != NO_BLOWUP:  # a frozen world: its last solve kept for the report
            return
        mrow = ev.mass_row(w)
        rz = scalar(0.0)
        rr = scalar(0.0)
        if i < n:
            rz, rr = prepare_row(F, jacobians, w, mrow, i, mass, inv_mass, free, x_all[w], v_all[w], clock, 0,
                                 ev.step_value(h_one, h_world, w), ev.step_value(hh_one, hh_world, w), acc_all[w],
                                 a0_out, pinv_out, dv_out, r_out, z_out, p_out)
        residual_sums(rz, rr, g, rz_part, rr_part)

    # world w's start_solve (a frozen world's solve is left as it ended);  cond = 1 while it runs
    @ev.kernel()
    def batch_pcg_start(
        tol: scalar,
        flag,
        rz_part: wp.array2d(dtype=scalar),
        rr_part: wp.array2d(dtype=scalar),
        # out:
        scal, flags, cond,
    ):
        g = wp.tid()
        w, t = world_thread(g, wp.static(reduce_block))
        if flag[w, 0] != NO_BLOWUP:
            return
        start_solve(t, tol, rz_part[w], rr_part[w], scal[w], flags[w])
        world_goes_on(t, w, flags, cond)

    # world w: q = M p - h df/dv p - h^2 df/dx p (nailed rows: 0);  partial sums of p . q
    # (the solo implicit_product)
    @ev.kernel(launch_bounds=bounds)
    def batch_implicit_product(
        # Model:
        mass, free,
        jacobians: J,
        n, threads,
        # State in:
        flags, x_all, v_all, p_all, kx_one, kv_one, kx_world, kv_world,
        # out:
        q_out: wp.array2d(dtype=vec3),
        pq_part: wp.array(dtype=scalar),
    ):
        g = wp.tid()
        w, i = world_thread(g, threads)
        if flags[w, DONE] != RUNNING:
            return
        kx = ev.step_value(kx_one, kx_world, w)
        kv = ev.step_value(kv_one, kv_world, w)
        mrow = ev.mass_row(w)
        pq = scalar(0.0)
        if i < n:
            q = vec3()
            if free[i] != scalar(0.0):
                x = x_all[w]
                v = v_all[w]
                p = p_all[w]
                pi = p[i]
                q = product(jacobians, w, i, x, v, p, x[i], v[i], pi, kx, kv, mass[mrow, i] * pi)
                pq = wp.dot(pi, q)
            q_out[w, i] = q
        partial_sum(pq, g, pq_part)

    # world w's alpha_step   (cond cleared: each beta sets it again while its world goes on)
    @ev.kernel()
    def batch_pcg_alpha(
        pq_part: wp.array2d(dtype=scalar),
        # out:
        scal, flags, cond,
    ):
        g = wp.tid()
        w, t = world_thread(g, wp.static(reduce_block))
        if g == 0:
            cond[0] = 0
        alpha_step(t, pq_part[w], scal[w], flags[w])

    # world w's update_at (r -= alpha q, z = P r; partial sums of r . z, r . r)
    @ev.kernel()
    def batch_pcg_update(
        n, threads, scal, flags,
        # State in:
        pinv: wp.array2d(dtype=sym33),
        q: wp.array2d(dtype=vec3),
        # out:
        r_out, z_out,
        rz_part: wp.array(dtype=scalar),
        rr_part: wp.array(dtype=scalar),
    ):
        g = wp.tid()
        w, i = world_thread(g, threads)
        update_at(i, g, n, scal[w], flags[w], pinv[w], q[w], r_out[w], z_out[w], rz_part, rr_part)

    # world w's beta_step;  cond = 1 while it goes on
    @ev.kernel()
    def batch_pcg_beta(
        max_iter: int,
        rz_part: wp.array2d(dtype=scalar),
        rr_part: wp.array2d(dtype=scalar),
        # out:
        scal, flags, cond,
    ):
        g = wp.tid()
        w, t = world_thread(g, wp.static(reduce_block))
        if flags[w, DONE] != RUNNING:
            return
        beta_step(t, max_iter, rz_part[w], rr_part[w], scal[w], flags[w])
        world_goes_on(t, w, flags, cond)

    # world w's direction_at (dv += alpha p;  p = z + beta p)
    @ev.kernel()
    def batch_pcg_direction(
        n, scal, flags,
        z: wp.array2d(dtype=vec3),
        # out:
        dv_out, p_out,
    ):
        w, i = wp.tid()
        direction_at(i, n, scal[w], flags[w], z[w], dv_out[w], p_out[w])

    # world w: v1 = v0 + dv;  x1 = x0 + h v1;  collisions;  watchdog;  iterations;  a solve that did
    # not converge raises the world's flag (the step not taken)   (the solo implicit_finish)
    @ev.kernel()
    def batch_implicit_finish(
        # Model:
        F, free,
        # State in:
        x_in: wp.array2d(dtype=vec3),
        v_in: wp.array2d(dtype=vec3),
        clock_in, a0,
        dv: wp.array2d(dtype=vec3),
        flags, h_one, dt_one, h_world, dt_world, limit,
        # out:
        total_iterations: wp.array(dtype=wp.int64),
        flag, x_out, v_out, clock_out,
    ):
        w, i = wp.tid()
        if flag[w, 0] != NO_BLOWUP:
            return
        h = ev.step_value(h_one, h_world, w)
        dt = ev.step_value(dt_one, dt_world, w)
        converged = flags[w, DONE] == CONVERGED
        if i == 0:
            total_iterations[w] = total_iterations[w] + wp.int64(flags[w, ITER])
            if converged:
                fused.advance_clock(clock_in[w], dt, clock_out[w])
            else:  # the step is not taken: the host finds the flag and reports the world
                fused.raise_flag(flag[w], int(clock_in[w, 1]), 0)
        if not converged:
            return
        xi = x_in[w, i]
        vi = v_in[w, i]
        if free[i] == scalar(0.0):  # nailed: exactly still
            x_out[w, i] = xi
            v_out[w, i] = vi
            return
        v1 = vi + dv[w, i]
        x1 = xi + h * v1
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, w, i, xi, vi, step_acceleration(a0[w, i], dv[w, i], h), x1, v1, free[i], h,
                             scalar(clock_in[w, 0]))
        fused.store_world_checked(w, i, x1, v1, limit, clock_in, flag, x_out, v_out)

    # world w: acc += each Jacobian scatter term's elements 0 .. count - 1 of (kx df/dx + kv df/dv) p, in
    # order (the CPU's pass, one thread a world; nothing unless guard[w, column] == go)
    @ev.kernel()
    def batch_jacobian_scatter(
        # Model:
        jacobians: J,
        count: int,
        guard: wp.array2d(dtype=wp.int32),
        column: int,
        go: int,
        # State in:
        x_all, v_all, p_all, kx_one, kv_one, kx_world, kv_world,
    ):
        w = wp.tid()
        if guard[w, column] != go:
            return
        kx = ev.step_value(kx_one, kx_world, w)
        kv = ev.step_value(kv_one, kv_world, w)
        x = x_all[w]
        v = v_all[w]
        p = p_all[w]
        for e in range(count):
            jacobian_scatter(jacobians, w, e, x, v, p, kx, kv)

    return {"prepare": batch_implicit_prepare, "start": batch_pcg_start, "product": batch_implicit_product,
            "alpha": batch_pcg_alpha, "update": batch_pcg_update, "beta": batch_pcg_beta,
            "direction": batch_pcg_direction, "finish": batch_implicit_finish, "scatter": batch_jacobian_scatter}
