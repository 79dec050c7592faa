"""Damped spring kernels (Witkin's force law).

Forces: one thread per particle walks the particle's springs in a CSR adjacency (in spring
order) and sums Witkin's force law with the particle as end a: no float atomics and no
per-spring intermediate array, so the result is bit-identical run after run on every device
(the two ends compute exactly negated forces: x_b - x_a = -(x_a - x_b) in floating point).

Jacobian products and diagonal blocks (implicit solvers) walk the same adjacency. J_s depends
on l only through lh lh^T and |l|, so both ends see the same J_s.

Energies: one thread per spring writes slots 2s (end a) and 2s + 1 (end b); a CSR gather
(``state.gather_incident``) sums them per particle.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# Below this length [m] a spring's direction is undefined and a fallback direction is used.
_EPS_LENGTH = 1.0e-9


@wp.func
def fallback_direction(s: int, ldot: Any):
    # Coincident ends: push apart along the relative velocity if there is one, else along a
    # pseudo-random direction that depends only on the spring index (deterministic), as seen
    # from end a (end b negates it).
    speed = wp.length(ldot)
    if speed > type(speed)(_EPS_LENGTH):
        return ldot / speed
    state = wp.rand_init(1234567, s)
    d = wp.sample_unit_sphere_surface(state)
    return type(ldot)(type(speed)(d[0]), type(speed)(d[1]), type(speed)(d[2]))


@wp.func
def spring_force_on_a(s: int, l: Any, ldot: Any, ks: Any, kd: Any, r: Any, b_end: bool):
    # Witkin's force on end a of spring s, l = x_a - x_b (with b_end: the caller is end b and
    # passed l = x_b - x_a, so the random fallback direction is negated)
    if r == type(r)(0.0):
        return -ks * l - kd * ldot
    length = wp.length(l)
    lh = l
    if length > type(length)(_EPS_LENGTH):
        lh = l / length
    else:
        lh = fallback_direction(s, ldot)
        if b_end and wp.length(ldot) <= type(length)(_EPS_LENGTH):
            lh = -lh
    return -(ks * (length - r) + kd * wp.dot(ldot, lh)) * lh


# f_i += sum over the springs s at i of -[ks (|l| - r) + kd (ldot . l)/|l|] l/|l|,  l = x_i - x_other
@wp.kernel
def spring_forces_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    slot_spring: wp.array(dtype=wp.int32),
    slot_other: wp.array(dtype=wp.int32),
    slot_ks: wp.array(dtype=Any),
    slot_kd: wp.array(dtype=Any),
    slot_rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    acc = f_out[i]
    for k in range(offsets[i], offsets[i + 1]):
        j = slot_other[k]
        code = slot_spring[k]  # s at end a, -(s + 1) at end b
        s = code
        if code < 0:
            s = -code - 1
        acc = acc + spring_force_on_a(s, xi - x[j], vi - v[j], slot_ks[k], slot_kd[k], slot_rest[k], code < 0)
    f_out[i] = acc


# e_s = 1/2 ks (|l| - r)^2
@wp.kernel
def spring_energy(
    # Model:
    ends: wp.array(dtype=wp.vec2i),
    ks: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    e_out: wp.array(dtype=Any),
):
    s = wp.tid()
    stretch = wp.length(x[ends[s][0]] - x[ends[s][1]]) - rest[s]
    e_out[s] = type(stretch)(0.5) * ks[s] * stretch * stretch


# --- Jacobians (for implicit solvers): Baraff & Witkin, with the compression clamp ---------------


# J = kx df_a/dx_a + kv df_a/dv_a;  df_a/dx_a = -ks [lh lh^T + max(1 - r/|l|, 0) (I - lh lh^T)],
# df_a/dv_a = -kd lh lh^T  (r = 0: -ks I and -kd I).  The damping term's x-derivative is dropped.
@wp.func
def spring_jacobian(s: int, l: Any, ldot: Any, ks: Any, kd: Any, r: Any, kx: Any, kv: Any):
    one = type(ks)(1.0)
    eye = wp.diag(type(l)(one, one, one))
    if r == type(ks)(0.0):
        return -(kx * ks + kv * kd) * eye
    length = wp.length(l)
    lh = l
    if length > type(length)(_EPS_LENGTH):
        lh = l / length
    else:
        lh = fallback_direction(s, ldot)
    c = wp.max(one - r / wp.max(length, type(length)(_EPS_LENGTH)), type(ks)(0.0))
    ll = wp.outer(lh, lh)
    return -(kx * ks + kv * kd) * ll - (kx * ks * c) * (eye - ll)


# out_i += sum over the springs s at i of J_s (p_i - p_other)   (df_i/dx_other = -df_i/dx_i)
@wp.kernel
def spring_jacobian_products_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    slot_spring: wp.array(dtype=wp.int32),
    slot_other: wp.array(dtype=wp.int32),
    slot_ks: wp.array(dtype=Any),
    slot_kd: wp.array(dtype=Any),
    slot_rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    pi = p[i]
    acc = out[i]
    for k in range(offsets[i], offsets[i + 1]):
        j = slot_other[k]
        s = wp.max(slot_spring[k], -slot_spring[k] - 1)  # s at end a, -(s + 1) at end b
        acc = acc + spring_jacobian(s, xi - x[j], vi - v[j], slot_ks[k], slot_kd[k], slot_rest[k], kx, kv) * (pi - p[j])
    out[i] = acc


# diag_i += sum over the springs s at i of J_s   (each particle's 3x3 diagonal block)
@wp.kernel
def spring_jacobian_diagonal_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    slot_spring: wp.array(dtype=wp.int32),
    slot_other: wp.array(dtype=wp.int32),
    slot_ks: wp.array(dtype=Any),
    slot_kd: wp.array(dtype=Any),
    slot_rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    diag_out: wp.array(dtype=Any),
):
    i = wp.tid()
    acc = diag_out[i]
    for k in range(offsets[i], offsets[i + 1]):
        j = slot_other[k]
        s = wp.max(slot_spring[k], -slot_spring[k] - 1)
        acc = acc + spring_jacobian(s, x[i] - x[j], v[i] - v[j], slot_ks[k], slot_kd[k], slot_rest[k], kx, kv)
    diag_out[i] = acc
