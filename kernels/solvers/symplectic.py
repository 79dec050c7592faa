"""Kernels of the symplectic solvers (particledyn/solvers/symplectic.py): kick and drift on the v and x
halves of a flat state."""

from typing import Any

import warp as wp

from .. import fused
from ..signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# v += kv rate; x += h v   (symplectic Euler's kick and drift, kv = h, rate = vdot; the implicit step's
# update, kv = 1, rate = dv: 1 dv = dv exactly; on the flat x and v halves, nailed particles (rate = 0,
# v = 0) exactly still). The separate kick and drift of Verlet are explicit.axpy in place.
@wp.kernel
@named(REFERENCE)
def kick_drift(
    rate: wp.array(dtype=Any),
    kv, h,
    # out:
    x_out, v_out,
):
    i = wp.tid()
    v1 = v_out[i] + kv * rate[i]
    v_out[i] = v1
    x_out[i] = x_out[i] + h * v1


# --- fused steps (the fast path): one kernel factory per solver, tailored to each scene -----------
# ev: a kernels.fused.Evaluation (the scene's applied / contact / respond functions). One thread
# per particle; on the CPU a scatter launch (each spring once) runs before each evaluation.


def make_symplectic_euler_step(ev):
    """Symplectic Euler in one launch: v1 = v0 + h f(x0, v0)/m; x1 = x0 + h v1; collisions; watchdog."""
    scalar = ev.scalar

    @ev.kernel()
    def symplectic_euler_step(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_in, v_in, clock_in, ext, h, dt, limit,
        # out:
        acc, flag, x_out, v_out, clock_out,
    ):
        i = wp.tid()
        if not fused.step_goes_on(i, flag, clock_in, dt, clock_out):
            return
        xi = x_in[i]
        vi = v_in[i]
        if free[i] == scalar(0.0):  # nailed: exactly still
            ev.discard(i, acc)
            x_out[i] = xi
            v_out[i] = vi
            return
        f0 = ev.applied(F, i, x_in, v_in, mass[i], scalar(clock_in[0]), ext, acc)
        f = ev.contact(F, i, xi, vi, f0, inv_mass[i], free[i], scalar(clock_in[0]))
        v1 = vi + h * (f * inv_mass[i])
        x1 = xi + h * v1
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, i, xi, vi, f0 * (inv_mass[i] * free[i]), x1, v1, free[i], h, scalar(clock_in[0]))
        fused.store_checked(i, x1, v1, limit, clock_in, flag, x_out, v_out)

    return fused.responding(symplectic_euler_step)


# v_half = v0 + h/2 a0; x1 = x0 + h v_half; v_pred = v_half + h/2 a0   (Verlet's kick-drift, hh = h/2;
# returns x1, v_pred, v_half)
@wp.func
def verlet_kick_drift(x0: Any, v0: Any, a0: Any, h: Any, hh: Any):
    vh = v0 + hh * a0
    return x0 + h * vh, vh + hh * a0, vh


# v1 = v_half + h/2 a1   (Verlet's closing kick, hh = h/2)
@wp.func
def verlet_kick(vh: Any, a1: Any, hh: Any):
    return vh + hh * a1


def verlet_particle_funcs(ev):
    """Velocity Verlet's two per-particle steps for an evaluation ``ev``, solo (kernels/fused.py) or
    batched (kernels/batch.py), called by the solo kernels on the system's arrays (w = mrow = 0, unused)
    and by the batched kernels on world w's (mass row mrow): the arrays the force walk reads (x_in, v_in,
    acc; Verlet's end: x_pred, v_pred) are passed as the world's rows (1-D views), the others whole and
    reached through ``ev.row`` and ``ev.store_checked`` (in a batch a row's view is made where it is first
    read: the clock's and the inverse masses' before the force walk, the rest after it), the forces through
    ``ev.world_applied``, ``world_contact``, ``world_respond``.

    Returns:
        (begin_at, end_at) ``@wp.func``.
    """
    S, vec3, scalar = ev.comp.struct, ev.vec3, ev.scalar
    vectors, scalars = wp.array(dtype=vec3), wp.array(dtype=scalar)
    applied, contact, respond, discard = ev.world_applied, ev.world_contact, ev.world_respond, ev.discard
    row, store_checked = ev.row, ev.store_checked

    # particle i (of world w): a0 = contact(f0)/m at (x0, v0) where fresh != 0 or with colliders (then also
    # a0_out = f0/m for the response), else the cache;  x_pred, v_pred, v_out = verlet_kick_drift  (nailed:
    # exactly still)
    @wp.func
    def begin_at(F: S, w: int, mrow: int, i: int, mass: Any, inv_mass: Any, free: scalars, x_in: vectors,
                 v_in: vectors, clock: Any, ext: Any, fresh: int, h: scalar, hh: scalar, acc: vectors, a_cache: Any,
                 a0_out: Any, x_pred: Any, v_pred: Any, v_out: Any):
        xi = x_in[i]
        vi = v_in[i]
        if free[i] == scalar(0.0):
            if fresh != 0 or wp.static(ev.has_respond):
                discard(i, acc)
            xp, vp, vo = row(x_pred, w), row(v_pred, w), row(v_out, w)
            xp[i] = xi
            vp[i] = vi
            vo[i] = vi
            return 0
        a = vec3()
        if fresh != 0 or wp.static(ev.has_respond):
            m, im = row(mass, mrow), row(inv_mass, mrow)
            f0 = applied(F, w, i, x_in, v_in, m[i], scalar(row(clock, w)[0]), ext, acc)
            if wp.static(ev.has_respond):
                row(a0_out, w)[i] = f0 * (im[i] * free[i])
            a = contact(F, w, i, xi, vi, f0, im[i], free[i], scalar(row(clock, w)[0])) * im[i]
        else:
            a = row(a_cache, w)[i]
        x1, vp1, vh = verlet_kick_drift(xi, vi, a, h, hh)
        xp, vp, vo = row(x_pred, w), row(v_pred, w), row(v_out, w)
        xp[i] = x1
        vp[i] = vp1
        vo[i] = vh
        return 0

    # particle i (of world w): a1 = contact(f0)/m at (x_pred, v_pred) and t + dt, cached;  v1 = verlet_kick(v_out,
    # a1); the colliders' response from (x_in, v_in, a0); the watchdog's store  (nailed: x_out = x_pred, a1 = 0)
    @wp.func
    def end_at(F: S, w: int, mrow: int, i: int, mass: Any, inv_mass: Any, free: scalars, x_in: Any, v_in: Any,
               clock: Any, ext: Any, x_pred: vectors, v_pred: vectors, a0: Any, h: scalar, hh: scalar, dt: wp.float64,
               limit: scalar, acc: vectors, a_cache: Any, flag: Any, x_out: Any, v_out: Any):
        x1 = x_pred[i]
        if free[i] == scalar(0.0):
            discard(i, acc)
            xo, ac = row(x_out, w), row(a_cache, w)
            xo[i] = x1
            ac[i] = vec3()
            return 0
        vp = v_pred[i]
        c = row(clock, w)
        f0 = applied(F, w, i, x_pred, v_pred, row(mass, mrow)[i], scalar(c[0] + dt), ext, acc)
        im = row(inv_mass, mrow)
        a1 = contact(F, w, i, x1, vp, f0, im[i], free[i], scalar(c[0] + dt)) * im[i]
        v1 = verlet_kick(row(v_out, w)[i], a1, hh)
        ac = row(a_cache, w)
        ac[i] = a1
        if wp.static(ev.has_respond):
            x1, v1 = respond(F, w, i, row(x_in, w)[i], row(v_in, w)[i], row(a0, w)[i], x1, v1, free[i], h,
                             scalar(c[0]))
        store_checked(w, i, x1, v1, limit, clock, flag, x_out, v_out)
        return 0

    return begin_at, end_at


def make_verlet_steps(ev):
    """Velocity Verlet in two launches (kick-drift, then evaluate-kick), as solvers/symplectic.py's
    Verlet: a0 is the last step's end acceleration (or evaluated afresh: first step, colliders); the
    per-particle steps are :func:`verlet_particle_funcs`' (shared with the batched kernels).

    Returns:
        (begin, end) kernels.
    """
    begin_at, end_at = verlet_particle_funcs(ev)

    # v_half = v0 + h/2 a0; x1 = x0 + h v_half; v_pred = v_half + h/2 a0   (x1, v_pred: where the
    # end of the step is evaluated; v_half kept in v_out)
    @ev.kernel()
    def verlet_begin(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_in, v_in, clock_in, ext,
        fresh: int,
        h, hh,
        # out:
        acc, a_cache, a0_out, flag, x_pred, v_pred, v_out,
    ):
        i = wp.tid()
        if flag[0] != fused.NO_BLOWUP:
            return
        begin_at(F, 0, 0, i, mass, inv_mass, free, x_in, v_in, clock_in, ext, fresh, h, hh, acc, a_cache, a0_out,
                 x_pred, v_pred, v_out)

    # a1 = f(x1, v_pred)/m; v1 = v_half + h/2 a1; collisions; watchdog
    @ev.kernel()
    def verlet_end(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_in, v_in, clock_in, ext, x_pred, v_pred, a0, h, hh, dt, limit,
        # out:
        acc, a_cache, flag, x_out, v_out, clock_out,
    ):
        i = wp.tid()
        if not fused.step_goes_on(i, flag, clock_in, dt, clock_out):
            return
        end_at(F, 0, 0, i, mass, inv_mass, free, x_in, v_in, clock_in, ext, x_pred, v_pred, a0, h, hh, dt, limit,
               acc, a_cache, flag, x_out, v_out)

    return verlet_begin, fused.responding(verlet_end)
