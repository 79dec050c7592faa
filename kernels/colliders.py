"""Point-plane collision physics (Witkin, "Bouncing off the Walls"), one thread per particle.

A plane k is a point P_k and a unit normal N_k; the allowed side is (X - P) . N >= 0. Per particle:
d = (X - P) . N is its distance to the wall, vn = N . V its normal velocity.

The physics is written once, as two ``@wp.func`` s that the reference kernels at the end of this
file and the fast path's generated kernels (particledyn.fused) both call:

- ``planes_contact`` (inside ``deriv_eval``): on the wall, moving along it and pushed into it, the
  contact force cancels the normal component of the applied force: F' = F_T.
- ``planes_respond`` (after a step, from the start of the step x0, v0 and the applied acceleration
  a0): particles on or behind a wall and heading in bounce, V' = V_T - k_r V_N, where the bounce
  would have taken them (several bounces a step, over several sweeps, and a clamp into the planes
  as the last resort); particles that cannot leave the wall come to rest on it, and Coulomb
  friction acts on them over the step, never reversing their motion.

Each thread writes only its own particle: no atomics, deterministic. Generic over precision:
literals are cast with ``type(x)(...)``.
"""

from typing import Any

import warp as wp

from .signatures import COLLIDERS, CONTACT_STATE, RESPOND_STATE, named, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Contact force (Witkin), each plane in turn: (X - P).N < eps (or behind), |N.V| < eps_v, F.N < 0
# => F' = F_T = F - (F.N) N
@wp.func
@signature(model={n: COLLIDERS[n] for n in ("points", "normals", "eps", "eps_v")}, state=CONTACT_STATE)
def planes_contact(
    # Model:
    points, normals, eps, eps_v,
    # State in:
    i, xi, vi, f, inv_m, free,
):
    zero = type(eps)(0.0)
    for k in range(points.shape[0]):
        n = normals[k]
        fn = wp.dot(f, n)
        if free > zero and wp.dot(xi - points[k], n) < eps and wp.abs(wp.dot(vi, n)) < eps_v and fn < zero:
            f = f - fn * n
    return f


# Normal response to one plane: (d, vn) -> (d', vn').  d0: distance at the start of the step;
# a: applied normal acceleration; e: restitution k_r.  Heading in (vn < 0) within eps of the wall, or
# crossed it within the step (d < 0 <= d0 + eps): it meets the wall at speed vc, vc^2 = vn^2 - 2 a d
# (a constant over the step), tau = 2 d / (vn + vc) ago (0 if not yet there); after V' = V_T - k_r V_N
# there: vn' = -e vc + a tau, d' = -e vc tau + a tau^2 / 2, so 1/2 vn'^2 - a d' = e^2 (1/2 vc^2) exactly.
# Behind the wall since before the step: projected back onto it, vn' = -e vn.
@wp.func
def plane_bounce(d: Any, vn: Any, d0: Any, a: Any, e: Any, eps: Any, dt: Any):
    zero = type(d)(0.0)
    half = type(d)(0.5)
    if vn >= zero:
        return wp.max(d, zero), vn
    if d < zero and d0 < -eps:
        return zero, -e * vn
    vc = -wp.sqrt(wp.max(vn * vn - type(d)(2.0) * a * d, zero))
    tau = wp.clamp(type(d)(2.0) * d / (vn + vc), zero, dt)
    vn_after = -e * vc + a * tau
    d_after = -e * vc * tau + half * a * tau * tau
    if d_after < zero:  # it would land again within the step: it is on the wall
        return zero, wp.max(vn_after, zero)
    return d_after, vn_after


# Coulomb friction over a step of a particle at rest on a plane (normal N), from the start of the step:
# tangential applied acceleration a_t, kinetic deceleration c = mu x (normal push) opposite the motion,
# both constant over the step.  u = V_T/|V_T| at the start, s0 = |V_T|:
# - s0 <= (c - a_t.u) dt: it stops after t_s = s0 / (c - a_t.u), having moved t_s/2 (V_T + a_perp t_s)
#   (forward along u, exactly s0^2 / (2 (c - a_t.u)): never past the stop, never back); then it stays
#   (|a_t| <= c, static friction) or slides from rest along a_t at |a_t| - c for the rest of the step;
# - at rest (s0 = 0) and |a_t| <= c: it stays where it started (static friction);
# - else it slides the whole step: the step's own (frictionless) motion less c dt (dt/2, 1) along the
#   mid-step sliding direction V_T + a_t dt/2.
# x_on, v_on: the step's end state on the wall; x0_on: the start of the step on the wall.
@wp.func
def friction_over_step(x_on: Any, v_on: Any, x0_on: Any, v0: Any, a0: Any, n: Any, c: Any, dt: Any):
    zero = type(c)(0.0)
    half = type(c)(0.5)
    one = type(c)(1.0)
    v0_t = v0 - wp.dot(v0, n) * n
    a_t = a0 - wp.dot(a0, n) * n
    # (|V_T| and |a_t| where they are needed: at rest |V_T|^2 = 0 and |a_t|^2 <= c^2, no square root; one division a
    # unit vector, not three. Sliding surely past the step, s0^2 > 4 (c^2 + |a_t|^2) dt^2 >= 2 ((c + |a_t|) dt)^2
    # (the deceleration c - a_t.u is at most c + |a_t|; a factor 2 for the rounding, and the bound at least 1e-30 so
    # its own rounding stays relative), it skips the stop's test: its square root and its unit vector)
    ss0 = wp.dot(v0_t, v0_t)
    if ss0 > zero:
        bound = wp.max((c * c + wp.dot(a_t, a_t)) * (dt * dt), type(c)(1.0e-30))
        if not (ss0 > type(c)(4.0) * bound):
            s0 = wp.length(v0_t)
            u = v0_t * (one / s0)
            decel = c - wp.dot(a_t, u)
            if decel > zero and s0 <= decel * dt:
                t_s = s0 / decel
                x_stop = x0_on + (half * t_s) * (v0_t + t_s * (a_t - wp.dot(a_t, u) * u))
                pull = wp.length(a_t)
                if pull <= c:
                    return x_stop, type(v0)()
                r = dt - t_s
                w = a_t * (one / pull)
                return x_stop + (half * (pull - c) * r * r) * w, ((pull - c) * r) * w
    elif wp.dot(a_t, a_t) <= c * c:
        return x0_on, type(v0)()
    slide = v0_t + (half * dt) * a_t
    size = wp.length(slide)
    u = type(v0)()
    if size > zero:
        u = slide * (one / size)
    return x_on - (half * c * dt * dt) * u, v_on - (c * dt) * u


def _plane_response(sure_rest: bool):
    """``respond_to_plane`` (the law below); ``sure_rest``: made to skip the bounce of a particle that surely comes
    to rest (the same results: for curved shapes, whose sliding particles head in at every step)."""

    # Collision response for one plane (Witkin): (X - P).N < eps and N.V < 0  =>  V' = V_T - k_r V_N, not
    # left behind the wall; pushed in (a < 0) and |N.V'| < eps_v - a dt => at rest on it (d = 0, vn = 0),
    # with Coulomb friction mu over the step (normal push -a).
    @wp.func
    def respond_to_plane(xi: Any, vi: Any, x0: Any, v0: Any, a0: Any, p: Any, n: Any, e: Any, mu: Any,
                         eps: Any, eps_v: Any, dt: Any):
        zero = type(dt)(0.0)
        d = wp.dot(xi - p, n)
        vn = wp.dot(vi, n)
        d0 = wp.dot(x0 - p, n)
        a = wp.dot(a0, n)  # applied normal acceleration at the start of the step (no contact force in it)
        # (sure_rest: pushed in and heading in slowly enough that it surely rests (below), whatever the bounce, the
        # bounce is skipped: its square root and division. After the bounce |vn'| <= max(e W, |a| dt) and
        # d' <= e W dt, W^2 = vn^2 + 2 |a| max(d, 0) (>= vc^2, vn^2); so |a| dt <= eps_v / 2, (e W)^2 <= eps_v^2 / 4
        # and (e W dt)^2 <= eps^2 / 4 rest it, with a factor 2 for the rounding. e = 0: every such particle.)
        sure = False
        if wp.static(sure_rest):
            if a < zero and vn < zero and -a * dt <= type(dt)(0.5) * eps_v:
                ew2 = e * e * (vn * vn - type(dt)(2.0) * a * wp.max(d, zero))
                sure = ew2 <= type(dt)(0.25) * eps_v * eps_v and ew2 * (dt * dt) <= type(dt)(0.25) * eps * eps
        d_new = zero
        vn_new = zero
        if not sure:
            d_new, vn_new = plane_bounce(d, vn, d0, a, e, eps, dt)
        # pushed in and too slow to leave the wall for a step (or to reach the contact band from any
        # stage state of a solver): at rest on it
        rest = sure or (a < zero and d_new < eps and wp.abs(vn_new) < eps_v - a * dt)
        if rest:
            d_new = zero
            vn_new = zero
        x_new = xi + (d_new - d) * n
        v_new = vi + (vn_new - vn) * n
        if rest and mu > zero:
            return friction_over_step(x_new, v_new, x0 + (zero - d0) * n, v0, a0, n, -mu * a, dt)
        return x_new, v_new

    return respond_to_plane


#: The response to one plane (the planes').
respond_to_plane = _plane_response(False)
#: The same law, skipping the bounce of a particle that surely rests (the shapes': on a curved surface a sliding
#: particle heads in at every step).
respond_to_plane_resting = _plane_response(True)


# Last resort, when a particle bounced more often within the step than the sweeps follow: onto each
# plane it is still behind, X' = P + (R - (R.N) N) with R = X - P (exact for axis-aligned planes), and
# heading out (vn < 0) it bounces, vn' = -k_r vn; passes until it is inside all planes.
@wp.func
def clamp_into_planes(points: wp.array(dtype=Any), normals: wp.array(dtype=Any), restitution: wp.array(dtype=Any),
                      limit: Any, passes: Any, xi: Any, vi: Any):
    zero = type(limit)(0.0)
    one = type(limit)(1.0)
    for sweep in range(passes):
        moved = int(0)
        for k in range(points.shape[0]):
            n = normals[k]
            r = xi - points[k]
            d = wp.dot(r, n)
            if d < limit:
                xi = points[k] + (r - d * n)
                vn = wp.dot(vi, n)
                if vn < zero:
                    vi = vi - ((one + restitution[k]) * vn) * n
                moved += 1
        if moved == 0:
            break
    return xi, vi


# After a step: each plane's response in turn (d < eps), friction once; then, while a correction or a
# bounce put the particle behind a plane (an acute corner, several bounces in a box within one step),
# sweeps again over the planes it is behind; still behind one after `sweeps` sweeps: clamped into them.
@wp.func
@signature(model={n: COLLIDERS[n] for n in ("points", "normals", "restitution", "friction", "eps", "eps_v", "sweeps")},
           state=RESPOND_STATE)
def planes_respond(
    # Model:
    points, normals, restitution, friction, eps, eps_v, sweeps,
    # State in (the start of the step, then the end of the step before the response):
    i, x0, v0, a0, xi, vi, free, dt,
):
    zero = type(dt)(0.0)
    if free == zero:
        return xi, vi
    limit = eps
    inside = int(0)
    for sweep in range(sweeps):
        touched = int(0)
        for k in range(points.shape[0]):
            if wp.dot(xi - points[k], normals[k]) < limit:
                mu = friction[k]
                if sweep > 0:
                    mu = zero  # friction acts once per step
                xi, vi = respond_to_plane(xi, vi, x0, v0, a0, points[k], normals[k], restitution[k], mu,
                                          eps, eps_v, dt)
                touched += 1
        limit = type(dt)(-0.01) * eps  # later sweeps: only the planes it was put behind
        if touched == 0:
            inside = 1
            break
    if inside == 0:
        xi, vi = clamp_into_planes(points, normals, restitution, limit, sweeps, xi, vi)
    return xi, vi


# --- the reference kernels: thin wrappers over the physics above ------------------------------------


# f_out[i] = planes_contact(f_out[i]): F' = F_T on the walls a particle rests on
@wp.kernel
@named(COLLIDERS)
def plane_contact_forces(
    # Model:
    points, normals, eps, eps_v, free, inv_mass,
    # State in:
    x, v,
    # out:
    f_out,
):
    i = wp.tid()
    f_out[i] = planes_contact(points, normals, eps, eps_v, i, x[i], v[i], f_out[i], inv_mass[i], free[i])


# (x, v)_out[i] = planes_respond(start of the step, (x, v)_out[i])
@wp.kernel
@named(COLLIDERS)
def plane_respond(
    # Model:
    points, normals, restitution, friction, eps, eps_v, sweeps, free,
    # State in (at the start of the step):
    x_start, v_start, a_start, dt,
    # out:
    x_out, v_out,
):
    i = wp.tid()
    xi, vi = planes_respond(points, normals, restitution, friction, eps, eps_v, sweeps, i, x_start[i], v_start[i],
                            a_start[i], x_out[i], v_out[i], free[i], dt)
    x_out[i] = xi
    v_out[i] = vi
