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


def make_verlet_steps(ev):
    """Velocity Verlet in two launches (kick-drift, then evaluate-kick), as solvers/symplectic.py's
    Verlet: a0 is the last step's end acceleration (or evaluated afresh: first step, colliders).

    Returns:
        (begin, end) kernels.
    """
    vec3, scalar = ev.vec3, ev.scalar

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
        xi = x_in[i]
        vi = v_in[i]
        if free[i] == scalar(0.0):
            if fresh != 0 or wp.static(ev.has_respond):
                ev.discard(i, acc)
            x_pred[i] = xi
            v_pred[i] = vi
            v_out[i] = vi
            return
        a = vec3()
        if fresh != 0 or wp.static(ev.has_respond):
            f0 = ev.applied(F, i, x_in, v_in, mass[i], scalar(clock_in[0]), ext, acc)
            if wp.static(ev.has_respond):
                a0_out[i] = f0 * (inv_mass[i] * free[i])
            a = ev.contact(F, i, xi, vi, f0, inv_mass[i], free[i], scalar(clock_in[0])) * inv_mass[i]
        else:
            a = a_cache[i]
        vh = vi + hh * a
        x_pred[i] = xi + h * vh
        v_pred[i] = vh + hh * a
        v_out[i] = vh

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
        x1 = x_pred[i]
        if free[i] == scalar(0.0):
            ev.discard(i, acc)
            x_out[i] = x1
            a_cache[i] = vec3()
            return
        vp = v_pred[i]
        f0 = ev.applied(F, i, x_pred, v_pred, mass[i], scalar(clock_in[0] + dt), ext, acc)
        a1 = ev.contact(F, i, x1, vp, f0, inv_mass[i], free[i], scalar(clock_in[0] + dt)) * inv_mass[i]
        v1 = v_out[i] + hh * a1
        a_cache[i] = a1
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, i, x_in[i], v_in[i], a0[i], x1, v1, free[i], h, scalar(clock_in[0]))
        fused.store_checked(i, x1, v1, limit, clock_in, flag, x_out, v_out)

    return verlet_begin, fused.responding(verlet_end)
