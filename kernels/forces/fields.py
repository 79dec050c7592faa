"""Force-field kernels: position/velocity/time-dependent forces on every particle.

Built-in fields keep their parameters in device arrays; a user field is a ``@wp.func
(x, v, t) -> vec3`` wrapped in a term by :func:`make_field_term`. The reference path launches each
term through the kernel generated from it (:func:`particledyn.fused.term_kernel`).
"""

from typing import Any

import warp as wp

from ..signatures import ENERGY_OUT, ENERGY_STATE, PARTICLE_STATE, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Uniform wind: f_i = c (w - v_i)   (linear air drag relative to the moving air)
@wp.func
@signature(model={"wind": wp.array(dtype=Any), "coeff": wp.array(dtype=Any)}, state=PARTICLE_STATE)
def wind_term(wind, coeff, i, x, v, xi, vi, m, t):
    return coeff[0] * (wind[0] - vi)


# The attractor's offset d = c - x of a point x and its softened squared distance |d|^2 + eps^2
@wp.func
def softened_offset(center: wp.array(dtype=Any), softening: wp.array(dtype=Any), x: Any):
    d = center[0] - x
    return d, wp.dot(d, d) + softening[0] * softening[0]


#: The model of a point attractor: its center c [m], strength s [N m^2] and softening length eps [m].
ATTRACTOR = {"center": wp.array(dtype=Any), "strength": wp.array(dtype=Any), "softening": wp.array(dtype=Any)}


# Point attractor: f_i = s (c - x_i) / (|c - x_i|^2 + eps^2)^(3/2)   (softened inverse square)
@wp.func
@signature(model=ATTRACTOR, state=PARTICLE_STATE)
def attractor_term(center, strength, softening, i, x, v, xi, vi, m, t):
    d, r2 = softened_offset(center, softening, xi)
    return strength[0] * d / (r2 * wp.sqrt(r2))


# Vortex about an axis a through c: f_i = s (a x r) / (|r_perp|^2 + eps^2),  r = x_i - c
@wp.func
@signature(model={"center": wp.array(dtype=Any), "axis": wp.array(dtype=Any), "strength": wp.array(dtype=Any),
                  "softening": wp.array(dtype=Any)}, state=PARTICLE_STATE)
def vortex_term(center, axis, strength, softening, i, x, v, xi, vi, m, t):
    a = axis[0]
    r = xi - center[0]
    rp = r - wp.dot(r, a) * a
    return strength[0] * wp.cross(a, r) / (wp.dot(rp, rp) + softening[0] * softening[0])


# Attractor potential: e_i = -s / sqrt(|c - x_i|^2 + eps^2)  (f = -grad e; free particles only)
@wp.kernel
@signature(model={**ATTRACTOR, "free": wp.array(dtype=Any)}, state=ENERGY_STATE, out=ENERGY_OUT)
def attractor_energy(center, strength, softening, free, x, e_out):
    i = wp.tid()
    _d, r2 = softened_offset(center, softening, x[i])
    e_out[i] = -free[i] * strength[0] / wp.sqrt(r2)


def make_field_term(fn, cast_to=None):
    """Returns the particle term ``f_i = fn(x_i, v_i, t)`` of a user ``@wp.func``.

    Args:
        fn: A Warp function ``(x: vec3, v: vec3, t: float) -> vec3`` giving a force [N].
        cast_to: ``(vec3 type, scalar type)`` the function was written for, when it differs from
            the system's precision: inputs are cast to it and the result cast back.
    """
    if cast_to is None:

        @wp.func
        @signature(state=PARTICLE_STATE)
        def field_term(i, x, v, xi, vi, m, t):
            return type(xi)(fn(xi, vi, t))

        return field_term

    vec_t, scalar_t = cast_to

    @wp.func
    @signature(state=PARTICLE_STATE)
    def field_term_cast(i, x, v, xi, vi, m, t):
        return type(xi)(fn(vec_t(xi), vec_t(vi), scalar_t(t)))

    return field_term_cast


_probes: dict = {}


def field_probe(term):
    """A kernel writing a field term's force at points and velocities at time t: ``probe(x, v, t, f_out)``
    (the watchdog's account of a blow-up)."""
    if term not in _probes:

        @wp.kernel(enable_backward=False, module="unique")
        def probe(x: wp.array(dtype=Any), v: wp.array(dtype=Any), t: Any, f_out: wp.array(dtype=Any)):
            i = wp.tid()
            f_out[i] = term(i, x, v, x[i], v[i], t, t)

        _probes[term] = probe
    return _probes[term]
