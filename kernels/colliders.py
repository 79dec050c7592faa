"""Point-plane collision kernels (Witkin, "Bouncing off the Walls"), one thread per particle.

A plane k is a point P_k and a unit normal N_k; the allowed side is (X - P) . N >= 0. Per particle:
d = (X - P) . N is its distance to the wall, vn = N . V its normal velocity.

- ``plane_contact_forces`` runs inside ``deriv_eval``: on the wall, moving along it and pushed into
  it, the contact force cancels the normal component of the applied force (F' = F_T) and adds
  Coulomb friction.
- ``plane_respond`` runs after a step: particles on or behind a wall and heading in bounce,
  V' = V_T - k_r V_N; particles that crossed a wall within the step are put where the bounce would
  have taken them; particles that cannot leave the wall come to rest on it.

Each thread writes only its own particle (and its own contact slots): no atomics, deterministic.
Generic over precision: literals are cast with ``type(x)(...)``.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Coulomb friction while in contact: kinetic -mu Fn V_T/|V_T| while sliding; at rest, static
# friction cancels F_T up to mu Fn (beyond that it slides: -mu Fn F_T/|F_T|)
@wp.func
def coulomb_friction(f_t: Any, v_t: Any, push: Any, mu: Any):
    cap = mu * push
    speed = wp.length(v_t)
    zero = type(speed)(0.0)
    if speed > zero:
        return -(cap / speed) * v_t
    pull = wp.length(f_t)
    if pull <= cap:
        return -f_t
    return -(cap / pull) * f_t


# Contact force (Witkin): |(X - P).N| < eps (or behind), |N.V| < eps_v, F.N < 0  =>  F' = F_T + friction
@wp.kernel
def plane_contact_forces(
    # Model:
    points: wp.array(dtype=Any),
    normals: wp.array(dtype=Any),
    friction: wp.array(dtype=Any),
    eps: Any,
    eps_v: Any,
    free: wp.array(dtype=Any),
    inv_mass: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    m = points.shape[0]
    f = f_out[i]
    zero = type(eps)(0.0)
    for k in range(m):
        n = normals[k]
        fn = wp.dot(f, n)
        if free[i] > zero and wp.dot(x[i] - points[k], n) < eps and wp.abs(wp.dot(v[i], n)) < eps_v and fn < zero:
            f_t = f - fn * n
            v_t = v[i] - wp.dot(v[i], n) * n
            f = f_t + coulomb_friction(f_t, v_t, -fn, friction[k])
    f_out[i] = f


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


# Collision response for one plane (Witkin): (X - P).N < eps and N.V < 0  =>  V' = V_T - k_r V_N, not
# left behind the wall; pushed in (a < 0) and |N.V'| < eps_v - a dt => at rest on it (d = 0, vn = 0), and
# stuck (V = 0) when friction would stop it within a step or its tangential velocity reversed.
@wp.func
def respond_to_plane(xi: Any, vi: Any, x0: Any, p: Any, n: Any, e: Any, mu: Any, a0: Any,
                     eps: Any, eps_v: Any, dt: Any):
    zero = type(dt)(0.0)
    d = wp.dot(xi - p, n)
    vn = wp.dot(vi, n)
    a = wp.dot(a0, n)  # applied normal acceleration at the start of the step (no contact force in it)
    d_new, vn_new = plane_bounce(d, vn, wp.dot(x0 - p, n), a, e, eps, dt)
    # pushed in and too slow to leave the wall for a step (or to reach the contact band from any
    # stage state of a solver): at rest on it
    rest = a < zero and d_new < eps and wp.abs(vn_new) < eps_v - a * dt
    if rest:
        d_new = zero
        vn_new = zero
    x_new = xi + (d_new - d) * n
    v_new = vi + (vn_new - vn) * n
    if rest and mu > zero:
        v_t = v_new - wp.dot(v_new, n) * n
        moved = x_new - x0
        reversed = wp.dot(moved - wp.dot(moved, n) * n, v_t) < zero
        if reversed or wp.length(v_t) <= -mu * a * dt:
            v_new = type(vi)()  # at rest on the wall and stuck: exactly still
    return x_new, v_new


# After a step: each plane's response in turn (d < eps); then, where a later plane's correction put the
# particle behind an earlier one (an acute corner), sweeps again over the planes it is behind.
@wp.kernel
def plane_respond(
    # Model:
    points: wp.array(dtype=Any),
    normals: wp.array(dtype=Any),
    restitution: wp.array(dtype=Any),
    friction: wp.array(dtype=Any),
    eps: Any,
    eps_v: Any,
    sweeps: int,
    free: wp.array(dtype=Any),
    # State in (at the start of the step):
    x_prev: wp.array(dtype=Any),
    a_prev: wp.array(dtype=Any),
    dt: Any,
    # out:
    x_out: wp.array(dtype=Any),
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    zero = type(dt)(0.0)
    if free[i] == zero:
        return
    m = points.shape[0]
    xi = x_out[i]
    vi = v_out[i]
    a0 = a_prev[i]
    limit = eps
    for sweep in range(sweeps):
        touched = int(0)
        for k in range(m):
            if wp.dot(xi - points[k], normals[k]) < limit:
                xi, vi = respond_to_plane(xi, vi, x_prev[i], points[k], normals[k], restitution[k], friction[k],
                                          a0, eps, eps_v, dt)
                touched += 1
        if touched == 0:
            break
        limit = type(dt)(-0.01) * eps  # later sweeps: only the planes it was put behind
    x_out[i] = xi
    v_out[i] = vi
