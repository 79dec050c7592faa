"""Force-field kernels: position/velocity/time-dependent forces on every particle.

Built-in fields keep their parameters in device arrays; a user field is a ``@wp.func
(x, v, t) -> vec3`` compiled into its own small kernel module by :func:`make_field_kernel`.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Uniform wind: f_i += c (w - v_i)   (linear air drag relative to the moving air)
@wp.kernel
def wind_forces(
    # Model:
    wind: wp.array(dtype=Any),
    coeff: wp.array(dtype=Any),
    # State in:
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    f_out[i] = f_out[i] + coeff[0] * (wind[0] - v[i])


# Point attractor: f_i += s (c - x_i) / (|c - x_i|^2 + eps^2)^(3/2)   (softened inverse square)
@wp.kernel
def attractor_forces(
    # Model:
    center: wp.array(dtype=Any),
    strength: wp.array(dtype=Any),
    softening: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    d = center[0] - x[i]
    r2 = wp.dot(d, d) + softening[0] * softening[0]
    f_out[i] = f_out[i] + strength[0] * d / (r2 * wp.sqrt(r2))


# Attractor potential: e_i = -s / sqrt(|c - x_i|^2 + eps^2)  (f = -grad e; free particles only)
@wp.kernel
def attractor_energy(
    # Model:
    center: wp.array(dtype=Any),
    strength: wp.array(dtype=Any),
    softening: wp.array(dtype=Any),
    free: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    e_out: wp.array(dtype=Any),
):
    i = wp.tid()
    d = center[0] - x[i]
    e_out[i] = -free[i] * strength[0] / wp.sqrt(wp.dot(d, d) + softening[0] * softening[0])


# Vortex about an axis through c: f_i += s (a x r) / (|r_perp|^2 + eps^2),  r = x_i - c
@wp.kernel
def vortex_forces(
    # Model:
    center: wp.array(dtype=Any),
    axis: wp.array(dtype=Any),
    strength: wp.array(dtype=Any),
    softening: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    a = axis[0]
    r = x[i] - center[0]
    rp = r - wp.dot(r, a) * a
    f_out[i] = f_out[i] + strength[0] * wp.cross(a, r) / (wp.dot(rp, rp) + softening[0] * softening[0])


def make_field_kernel(fn, cast_to=None):
    """Returns a kernel ``f_i += fn(x_i, v_i, t)`` for a user ``@wp.func``.

    Args:
        fn: A Warp function ``(x: vec3, v: vec3, t: float) -> vec3`` giving a force [N].
        cast_to: ``(vec3 type, scalar type)`` the function was written for, when it differs from
            the system's precision: inputs are cast to it and the result cast back.
    """
    if cast_to is None:

        @wp.kernel(enable_backward=False, module="unique")
        def field_forces(
            x: wp.array(dtype=Any),
            v: wp.array(dtype=Any),
            t: Any,
            # out:
            f_out: wp.array(dtype=Any),
        ):
            i = wp.tid()
            f_out[i] = f_out[i] + type(f_out[i])(fn(x[i], v[i], t))

        return field_forces

    vec_t, scalar_t = cast_to

    @wp.kernel(enable_backward=False, module="unique")
    def field_forces_cast(
        x: wp.array(dtype=Any),
        v: wp.array(dtype=Any),
        t: Any,
        # out:
        f_out: wp.array(dtype=Any),
    ):
        i = wp.tid()
        f_out[i] = f_out[i] + type(f_out[i])(fn(vec_t(x[i]), vec_t(v[i]), scalar_t(t)))

    return field_forces_cast
