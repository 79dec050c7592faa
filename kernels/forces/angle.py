"""Angle-spring kernels: an n-ary (three-particle) force, one thread per element.

Element (a, b, c) with b the vertex; theta is the angle between u = x_a - x_b and w = x_c - x_b.
E = 1/2 k (theta - theta0)^2 and f = -(k (theta - theta0) + kd dtheta/dt) grad theta, with
  grad_a theta = -(n x u_hat) / |u|,   grad_c theta = -(w_hat x n) / |w|,   grad_b = -(grad_a + grad_c),
n the unit normal of the plane of u and w. Slots 3e, 3e + 1, 3e + 2 hold the forces on a, b, c.
"""

from typing import Any

import warp as wp

from ..signatures import (ENERGY_OUT, ENERGY_STATE, INCIDENT_SLOTS, PARTICLE_STATE, SCATTER_OUT, SCATTER_STATE, named,
                          signature)

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

_EPS = 1.0e-9


#: The model of a set of angle springs: element e's particles elems[e] = (a, b, c) (b the vertex), its
#: stiffness k[e] [N m/rad], damping kd[e] [N m s/rad] and rest angle theta0[e] [rad].
ANGLES = {"elems": wp.array(dtype=wp.vec3i), "k": wp.array(dtype=Any), "kd": wp.array(dtype=Any),
          "theta0": wp.array(dtype=Any)}


@wp.func
def angle_of(u: Any, w: Any):
    return wp.atan2(wp.length(wp.cross(u, w)), wp.dot(u, w))


# f = -(k (theta - theta0) + kd thetadot) grad theta  on the three particles (a, b, c) of element e
@wp.func
@named({**ANGLES, **SCATTER_STATE})
def angle_element_forces(e, elems, k, kd, theta0, x, v):
    ia = elems[e][0]
    ib = elems[e][1]
    ic = elems[e][2]
    u = x[ia] - x[ib]
    w = x[ic] - x[ib]
    lu = wp.length(u)
    lw = wp.length(w)
    fa = type(u)()
    fc = type(u)()
    if lu > type(lu)(_EPS) and lw > type(lu)(_EPS):
        uh = u / lu
        wh = w / lw
        nn = wp.cross(uh, wh)
        sn = wp.length(nn)
        if sn > type(lu)(_EPS):
            n = nn / sn
            theta = wp.atan2(sn, wp.dot(uh, wh))
            ga = -wp.cross(n, uh) / lu
            gc = -wp.cross(wh, n) / lw
            gb = -(ga + gc)
            thetadot = wp.dot(ga, v[ia]) + wp.dot(gb, v[ib]) + wp.dot(gc, v[ic])
            mag = k[e] * (theta - theta0[e]) + kd[e] * thetadot
            fa = -mag * ga
            fc = -mag * gc
    return fa, -(fa + fc), fc


# Fast-path particle term: f_i = sum over the elements at i (CSR slots 3 e + role) of its role's force
@wp.func
@signature(model={**INCIDENT_SLOTS, **ANGLES}, state=PARTICLE_STATE)
def angle_gather(offsets, slots, elems, k, kd, theta0, i, x, v, xi, vi, m, t):
    acc = type(xi)()
    for s in range(offsets[i], offsets[i + 1]):
        e = slots[s] // 3
        role = slots[s] - 3 * e
        fa, fb, fc = angle_element_forces(e, elems, k, kd, theta0, x, v)
        if role == 0:
            acc = acc + fa
        elif role == 1:
            acc = acc + fb
        else:
            acc = acc + fc
    return acc


# Fast-path scatter term (CPU): element e computed once, added to its three particles
@wp.func
@signature(model=ANGLES, state=SCATTER_STATE, out=SCATTER_OUT)
def angle_scatter(elems, k, kd, theta0, e, x, v, t, f):
    fa, fb, fc = angle_element_forces(e, elems, k, kd, theta0, x, v)
    f[elems[e][0]] = f[elems[e][0]] + fa
    f[elems[e][1]] = f[elems[e][1]] + fb
    f[elems[e][2]] = f[elems[e][2]] + fc


# Reference kernel: the three forces of element e into slots 3e, 3e + 1, 3e + 2 (then a CSR gather)
@wp.kernel
@signature(model=ANGLES, state={"x": wp.array(dtype=Any), "v": wp.array(dtype=Any)},
           out={"slot_f_out": wp.array(dtype=Any)})
def angle_forces(elems, k, kd, theta0, x, v, slot_f_out):
    e = wp.tid()
    fa, fb, fc = angle_element_forces(e, elems, k, kd, theta0, x, v)
    slot_f_out[3 * e] = fa
    slot_f_out[3 * e + 1] = fb
    slot_f_out[3 * e + 2] = fc


# e_e = 1/2 k (theta - theta0)^2
@wp.kernel
@signature(model={"elems": ANGLES["elems"], "k": ANGLES["k"], "theta0": ANGLES["theta0"]}, state=ENERGY_STATE,
           out=ENERGY_OUT)
def angle_energy(elems, k, theta0, x, e_out):
    e = wp.tid()
    xb = x[elems[e][1]]
    d = angle_of(x[elems[e][0]] - xb, x[elems[e][2]] - xb) - theta0[e]
    e_out[e] = type(d)(0.5) * k[e] * d * d
