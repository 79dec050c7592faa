"""Damped springs: Witkin's force law, its Jacobian, and the reference walks that apply them.

Witkin's law is written once, in :func:`spring_force`, and its Jacobian (Baraff & Witkin, with the
compression clamp) once, in :func:`spring_jacobian`; every walk over a spring set calls them: the
reference walks below (launched as the reference kernels generated from their terms,
:func:`particledyn.fused.term_kernel`) and the fast path's walks (:mod:`.spring_walks`: the CPU's
scatter, the GPU's ELL gathers).

The reference walks are CSR gathers: one thread per particle walks the particle's springs in a
per-particle adjacency (in spring order) and sums the force on it (:func:`spring_gather`, also the
fast path's fallback where the ELL layout cannot hold a scene). Each slot holds only the other end
(int32) and the spring's parameter class (int32 into small ks / kd / rest tables: a cloth has three
or four classes). No float atomics, so the result is bit-identical run after run on every device
(the two ends compute exactly negated forces: x_b - x_a = -(x_a - x_b) in floating point).

Jacobian products and diagonal blocks (implicit solvers) walk the same adjacency. J_s depends on l
only through lh lh^T and |l|, so both ends see the same J_s.
"""

from typing import Any

import warp as wp

from ..signatures import (DIAGONAL_STATE, ENERGY_OUT, ENERGY_STATE, PARTICLE_STATE, PRODUCT_STATE,
                          signature)

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# Below this length [m] a spring's direction is undefined and a fallback direction is used.
_EPS_LENGTH = 1.0e-9

@wp.func
def fallback_direction(i: int, j: int, ldot: Any):
    # Coincident ends i, j: push apart along the relative velocity if there is one, else along a
    # pseudo-random direction that depends only on the pair (deterministic), as seen from the
    # lower-indexed end (the other end negates it).
    speed = wp.length(ldot)
    if speed > type(speed)(_EPS_LENGTH):
        return ldot / speed
    state = wp.rand_init(wp.min(i, j) * 7919 + 1234567, wp.max(i, j))
    d = wp.sample_unit_sphere_surface(state)
    lh = type(ldot)(type(speed)(d[0]), type(speed)(d[1]), type(speed)(d[2]))
    if i > j:
        lh = -lh
    return lh


# l / |l| given |l| = length > 0: one division, three products
@wp.func
def spring_unit(l: Any, length: Any):
    return l * (type(length)(1.0) / length)


# Witkin's law along the unit direction lh of a spring of length |l|:
#   f_i = -[ks (|l| - r) + kd (ldot . lh)] lh
@wp.func
def spring_law(length: Any, lh: Any, ldot: Any, ks: Any, kd: Any, r: Any):
    return -(ks * (length - r) + kd * wp.dot(ldot, lh)) * lh


# Witkin's force on end i of a spring to j with rest length r != 0:
#   f_i = -[ks (|l| - r) + kd (ldot . l)/|l|] l/|l|,  l = x_i - x_j
@wp.func
def spring_force_with_rest(i: int, j: int, l: Any, ldot: Any, ks: Any, kd: Any, r: Any):
    length = wp.length(l)
    lh = l
    if length > type(length)(_EPS_LENGTH):
        lh = spring_unit(l, length)
    else:
        lh = fallback_direction(i, j, ldot)
    return spring_law(length, lh, ldot, ks, kd, r)


# Witkin's force on end i of a spring to j: the law above; rest r = 0: f_i = -ks l - kd ldot (smooth
# at l = 0)
@wp.func
def spring_force(i: int, j: int, l: Any, ldot: Any, ks: Any, kd: Any, r: Any):
    if r == type(r)(0.0):
        return -ks * l - kd * ldot
    return spring_force_with_rest(i, j, l, ldot, ks, kd, r)


#: The model arrays of a CSR walk over a spring set: particle i's slots offsets[i] .. offsets[i+1], slot k's
#: other end other[k] and parameter class cls[k], a class c's (ks[c], kd[c], rest[c]).
CSR_SPRINGS = {"offsets": wp.array(dtype=wp.int32), "other": wp.array(dtype=wp.int32),
               "cls": wp.array(dtype=wp.int32), "ks": wp.array(dtype=Any), "kd": wp.array(dtype=Any),
               "rest": wp.array(dtype=Any)}


# Fast-path particle term: f_i = sum over the springs at i (CSR slots offsets[i] .. offsets[i+1])
@wp.func
@signature(model=CSR_SPRINGS, state=PARTICLE_STATE)
def spring_gather(offsets, other, cls, ks, kd, rest, i, x, v, xi, vi, m, t):
    acc = type(xi)()
    for k in range(offsets[i], offsets[i + 1]):
        j = other[k]
        c = cls[k]
        acc = acc + spring_force(i, j, xi - x[j], vi - v[j], ks[c], kd[c], rest[c])
    return acc


# e_s = 1/2 ks (|l| - r)^2 of a spring stretched by stretch = |l| - r
@wp.func
def spring_potential(stretch: Any, ks: Any):
    return type(stretch)(0.5) * ks * stretch * stretch


# e_s = spring_potential(|l| - r, ks)
@wp.kernel
@signature(model={"ends": wp.array(dtype=wp.vec2i), "cls": wp.array(dtype=wp.int32), "ks": wp.array(dtype=Any),
                  "rest": wp.array(dtype=Any)}, state=ENERGY_STATE, out=ENERGY_OUT)
def spring_energy(ends, cls, ks, rest, x, e_out):
    s = wp.tid()
    c = cls[s]
    e_out[s] = spring_potential(wp.length(x[ends[s][0]] - x[ends[s][1]]) - rest[c], ks[c])


# --- Jacobians (for implicit solvers): Baraff & Witkin, with the compression clamp ---------------
# The law is written once, in spring_jacobian; the Jacobian terms (fast-path functions of kind
# "jacobian_product" / "jacobian_diagonal", see particledyn/solvers/implicit.py), the walks of
# spring_walks.py and the reference walks below call it. Both ends of a spring see the same J_s.


# J_s = kx df_i/dx_i + kv df_i/dv_i = a lh lh^T + c (I - lh lh^T),  with
#   a = -(kx ks + kv kd),  c = -kx ks max(1 - r/|l|, 0)   (clamped under compression: definite);
#   r = 0: J_s = a I (returned as lh = 0, c = a).  df_i/dx_j = -df_i/dx_i; the damping term's
#   x-derivative is dropped. v[j] is read only for coincident ends (the fallback direction).
@wp.func
def spring_jacobian(i: int, j: int, l: Any, vi: Any, v: wp.array(dtype=Any), ks: Any, kd: Any, r: Any,
                    kx: Any, kv: Any):
    a = -(kx * ks + kv * kd)
    if r == type(ks)(0.0):
        return type(l)(), a, a
    lh, g = spring_direction(i, j, l, vi, v, r)
    return lh, a, -(kx * ks) * g


# (lh, max(1 - r/|l|, 0)) of a spring with rest r != 0: the part of J_s that kx, kv do not change
@wp.func
def spring_direction(i: int, j: int, l: Any, vi: Any, v: wp.array(dtype=Any), r: Any):
    one = type(r)(1.0)
    length = wp.length(l)
    lh = l
    inv = one / type(r)(_EPS_LENGTH)
    if length > type(length)(_EPS_LENGTH):
        inv = one / length
        lh = l * inv
    else:
        lh = fallback_direction(i, j, vi - v[j])
    return lh, wp.max(one - r * inv, type(r)(0.0))


# J_s = c I + (a - c) lh lh^T   (the 3x3 block itself: the diagonal terms' share)
@wp.func
def spring_jacobian_matrix(lh: Any, a: Any, c: Any):
    return wp.diag(type(lh)(c, c, c)) + (a - c) * wp.outer(lh, lh)


# J_s d = c d + (a - c) (lh . d) lh
@wp.func
def spring_jacobian_times(lh: Any, a: Any, c: Any, d: Any):
    return c * d + ((a - c) * wp.dot(lh, d)) * lh


# Slot k of a CSR spring adjacency at particle i (xi, vi: its state): the other end j and J_s = (lh, a, c) of
# spring_jacobian, the spring's (ks, kd, r) those of its class cls[k]
@wp.func
def csr_spring_jacobian(other: wp.array(dtype=wp.int32), cls: wp.array(dtype=wp.int32), ks: wp.array(dtype=Any),
                        kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), k: int, i: int, x: wp.array(dtype=Any),
                        v: wp.array(dtype=Any), xi: Any, vi: Any, kx: Any, kv: Any):
    j = other[k]
    s = cls[k]
    lh, a, c = spring_jacobian(i, j, xi - x[j], vi, v, ks[s], kd[s], rest[s], kx, kv)
    return j, lh, a, c


# Jacobian product term: sum over the springs at i of J_s (p_i - p_j)
@wp.func
@signature(model=CSR_SPRINGS, state=PRODUCT_STATE)
def spring_jacobian_product(offsets, other, cls, ks, kd, rest, i, x, v, p, xi, vi, pi, kx, kv):
    acc = type(xi)()
    for k in range(offsets[i], offsets[i + 1]):
        j, lh, a, c = csr_spring_jacobian(other, cls, ks, kd, rest, k, i, x, v, xi, vi, kx, kv)
        acc = acc + spring_jacobian_times(lh, a, c, pi - p[j])
    return acc


# Jacobian diagonal term: sum over the springs at i of J_s = c I + (a - c) lh lh^T
@wp.func
@signature(model=CSR_SPRINGS, state=DIAGONAL_STATE)
def spring_jacobian_diagonal(offsets, other, cls, ks, kd, rest, i, x, v, xi, vi, kx, kv):
    acc = wp.diag(type(xi)())
    for k in range(offsets[i], offsets[i + 1]):
        _j, lh, a, c = csr_spring_jacobian(other, cls, ks, kd, rest, k, i, x, v, xi, vi, kx, kv)
        acc = acc + spring_jacobian_matrix(lh, a, c)
    return acc

