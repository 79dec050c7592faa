"""Damped spring kernels (Witkin's force law), over a compact per-particle adjacency.

Witkin's law is written once, in :func:`spring_force`; everything else calls it:

- :func:`spring_gather` (a fast-path "particle" term, and the reference kernel
  :func:`spring_forces_gather`): one thread per particle walks the particle's springs in a CSR
  adjacency (in spring order) and sums the force on it. Each slot holds only the other end
  (int32) and the spring's parameter class (int32 into small ks / kd / rest tables: a cloth has
  three or four classes), no per-slot float copies. No float atomics, so the result is
  bit-identical run after run on every device (the two ends compute exactly negated forces:
  x_b - x_a = -(x_a - x_b) in floating point).
- :func:`spring_scatter` (the fast path's "scatter" term on the CPU, whose launches run on one
  thread): one spring at a time, computed once and added to both ends.

Jacobian products and diagonal blocks (implicit solvers) walk the same adjacency. J_s depends
on l only through lh lh^T and |l|, so both ends see the same J_s.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# Below this length [m] a spring's direction is undefined and a fallback direction is used.
_EPS_LENGTH = 1.0e-9

# Spring ends are validated 0 <= a < particle count <= 2^31 - 1: masking with this is the identity on
# them, and it tells the CPU compiler that the index is not negative (Warp's array access otherwise
# adds the wrap of a negative index to every access through it).
_INDEX_MASK = wp.constant(0x7FFFFFFF)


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


# Fast-path particle term: f_i = sum over the springs at i (CSR slots offsets[i] .. offsets[i+1])
@wp.func
def spring_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    acc = type(xi)()
    for k in range(offsets[i], offsets[i + 1]):
        j = other[k]
        c = cls[k]
        acc = acc + spring_force(i, j, xi - x[j], vi - v[j], ks[c], kd[c], rest[c])
    return acc


# Fast-path scatter term (CPU): spring e computed once, f_a += f, f_b -= f   (params[e] = (ks, kd, r):
# one load per spring, where the CPU pays an index computation per array access)
@wp.func
def spring_scatter(
    # Model:
    ends: wp.array(dtype=wp.vec2i),
    params: wp.array(dtype=Any),
    # State in:
    e: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    # out:
    f: wp.array(dtype=Any),
):
    ab = ends[e]
    a = ab[0] & _INDEX_MASK
    b = ab[1] & _INDEX_MASK
    q = params[e]
    fa = spring_force(a, b, x[a] - x[b], v[a] - v[b], q[0], q[1], q[2])
    wp.atomic_add(f, a, fa)  # on the CPU a plain add (one index computation), in launch order
    wp.atomic_sub(f, b, fa)


# The scatter term of a spring set without a zero rest length (Springs.fused_terms picks it at bind
# time): spring_scatter's sums without the test of r per spring
@wp.func
def spring_scatter_with_rest(
    # Model:
    ends: wp.array(dtype=wp.vec2i),
    params: wp.array(dtype=Any),
    # State in:
    e: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    # out:
    f: wp.array(dtype=Any),
):
    ab = ends[e]
    a = ab[0] & _INDEX_MASK
    b = ab[1] & _INDEX_MASK
    q = params[e]
    fa = spring_force_with_rest(a, b, x[a] - x[b], v[a] - v[b], q[0], q[1], q[2])
    wp.atomic_add(f, a, fa)
    wp.atomic_sub(f, b, fa)


#: Springs per element of :func:`spring_scatter_group`.
SCATTER_GROUP = 8


# The force on end a of spring e (r != 0) and whether its length is above the fallback's
@wp.func
def spring_share(ends: wp.array(dtype=wp.vec2i), params: wp.array(dtype=Any), e: int, x: wp.array(dtype=Any),
                 v: wp.array(dtype=Any)):
    ab = ends[e]
    a = ab[0] & _INDEX_MASK
    b = ab[1] & _INDEX_MASK
    q = params[e]
    l = x[a] - x[b]
    length = wp.length(l)
    return a, b, spring_law(length, spring_unit(l, length), v[a] - v[b], q[0], q[1], q[2]), length > type(length)(
        _EPS_LENGTH)


# The scatter term of a spring set without a zero rest length on the CPU, SCATTER_GROUP springs an
# element: the group's forces in straight-line code (the compiler computes them side by side, in
# SIMD lanes where it can), then added to both ends in spring order, so spring_scatter_with_rest's
# sums, bit for bit; a group with a spring at the fallback's length (or the last, short group)
# goes spring by spring (on a 2-core AMD EPYC the pass over a 256 x 256 cloth's springs took 3.11
# instead of 3.50 ms: benchmarks/NOTES.md)
@wp.func
def spring_scatter_group(
    # Model:
    count: int,
    ends: wp.array(dtype=wp.vec2i),
    params: wp.array(dtype=Any),
    # State in:
    g: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    # out:
    f: wp.array(dtype=Any),
):
    e = g * wp.static(SCATTER_GROUP)
    if e + wp.static(SCATTER_GROUP) <= count:
        a0, b0, f0, ok0 = spring_share(ends, params, e, x, v)
        a1, b1, f1, ok1 = spring_share(ends, params, e + 1, x, v)
        a2, b2, f2, ok2 = spring_share(ends, params, e + 2, x, v)
        a3, b3, f3, ok3 = spring_share(ends, params, e + 3, x, v)
        a4, b4, f4, ok4 = spring_share(ends, params, e + 4, x, v)
        a5, b5, f5, ok5 = spring_share(ends, params, e + 5, x, v)
        a6, b6, f6, ok6 = spring_share(ends, params, e + 6, x, v)
        a7, b7, f7, ok7 = spring_share(ends, params, e + 7, x, v)
        if ok0 and ok1 and ok2 and ok3 and ok4 and ok5 and ok6 and ok7:
            f[a0] = f[a0] + f0
            f[b0] = f[b0] - f0
            f[a1] = f[a1] + f1
            f[b1] = f[b1] - f1
            f[a2] = f[a2] + f2
            f[b2] = f[b2] - f2
            f[a3] = f[a3] + f3
            f[b3] = f[b3] - f3
            f[a4] = f[a4] + f4
            f[b4] = f[b4] - f4
            f[a5] = f[a5] + f5
            f[b5] = f[b5] - f5
            f[a6] = f[a6] + f6
            f[b6] = f[b6] - f6
            f[a7] = f[a7] + f7
            f[b7] = f[b7] - f7
            return
    for k in range(e, wp.min(e + wp.static(SCATTER_GROUP), count)):
        spring_scatter_with_rest(ends, params, k, x, v, t, f)


# Reference "accumulate" kernel: f_i += spring_gather(i)
@wp.kernel
def spring_forces_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    xi = x[i]
    zero = type(xi[0])(0.0)  # m and t: the spring term uses neither
    f_out[i] = f_out[i] + spring_gather(offsets, other, cls, ks, kd, rest, i, x, v, xi, v[i], zero, zero)


# e_s = 1/2 ks (|l| - r)^2
@wp.kernel
def spring_energy(
    # Model:
    ends: wp.array(dtype=wp.vec2i),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    e_out: wp.array(dtype=Any),
):
    s = wp.tid()
    c = cls[s]
    stretch = wp.length(x[ends[s][0]] - x[ends[s][1]]) - rest[c]
    e_out[s] = type(stretch)(0.5) * ks[c] * stretch * stretch


# --- Jacobians (for implicit solvers): Baraff & Witkin, with the compression clamp ---------------
# The law is written once, in spring_jacobian; the Jacobian terms (fast-path functions of kind
# "jacobian_product" / "jacobian_diagonal", see particledyn/solvers/implicit.py) and the
# reference kernels below call it. Both ends of a spring see the same J_s.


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


# Jacobian product term: sum over the springs at i of J_s (p_i - p_j)
@wp.func
def spring_jacobian_product(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
):
    acc = type(xi)()
    for k in range(offsets[i], offsets[i + 1]):
        j = other[k]
        s = cls[k]
        lh, a, c = spring_jacobian(i, j, xi - x[j], vi, v, ks[s], kd[s], rest[s], kx, kv)
        acc = acc + spring_jacobian_times(lh, a, c, pi - p[j])
    return acc


# Jacobian scatter term (CPU, whose launches run one thread at a time, in order): spring e computed
# once, acc_a += J_s (p_a - p_b), acc_b -= J_s (p_a - p_b): the gather's sums, in the same (spring)
# order, with the other end's exactly negated terms, so the same bits at half the work
@wp.func
def spring_jacobian_scatter(
    # Model:
    ends: wp.array(dtype=wp.vec2i),
    params: wp.array(dtype=Any),
    # State in:
    e: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    acc: wp.array(dtype=Any),
):
    ab = ends[e]
    a = ab[0] & _INDEX_MASK
    b = ab[1] & _INDEX_MASK
    q = params[e]
    lh, ca, cc = spring_jacobian(a, b, x[a] - x[b], v[a], v, q[0], q[1], q[2], kx, kv)
    y = spring_jacobian_times(lh, ca, cc, p[a] - p[b])
    acc[a] = acc[a] + y
    acc[b] = acc[b] - y


# Jacobian diagonal term: sum over the springs at i of J_s = c I + (a - c) lh lh^T
@wp.func
def spring_jacobian_diagonal(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    kx: Any,
    kv: Any,
):
    acc = wp.diag(type(xi)())
    for k in range(offsets[i], offsets[i + 1]):
        j = other[k]
        s = cls[k]
        lh, a, c = spring_jacobian(i, j, xi - x[j], vi, v, ks[s], kd[s], rest[s], kx, kv)
        acc = acc + spring_jacobian_matrix(lh, a, c)
    return acc


# Reference kernel: out_i += spring_jacobian_product(i)   ((kx df/dx + kv df/dv) p)
@wp.kernel
def spring_jacobian_products_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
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
    out[i] = out[i] + spring_jacobian_product(offsets, other, cls, ks, kd, rest, i, x, v, p, x[i], v[i], p[i], kx, kv)


# Reference kernel: diag_i += spring_jacobian_diagonal(i)   (each particle's 3x3 diagonal block)
@wp.kernel
def spring_jacobian_diagonal_gather(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    other: wp.array(dtype=wp.int32),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    kx: Any,
    kv: Any,
    # out:
    diag_out: wp.array(dtype=Any),
):
    i = wp.tid()
    diag_out[i] = diag_out[i] + spring_jacobian_diagonal(offsets, other, cls, ks, kd, rest, i, x, v, x[i], v[i], kx, kv)




# --- the ELL walks: slots in groups of ELL_GROUP, every load of a group before its arithmetic -------
#
# A thread's walk is a chain of dependent loads (the slot, then the other end's state); one slot at
# a time, a particle of 12 springs waits for 12 such chains in a row (the fused kernels on an H200
# ran at ~1/4 of the memory bandwidth, not faster than on an H100). A group's four slots, their
# other ends' states and their classes' parameters are loaded first, in straight-line code, so the
# loads are in flight together; then the shares are added in slot order. An empty slot (-1: the
# width is padded to whole groups) is read as a spring to particle 0 of class 0, whose share is
# computed and not added (wp.where: the sum's bits are the slot-at-a-time walk's).

#: Slots per group (ELL widths are padded to whole groups).
ELL_GROUP = 4


# The four slots k .. k+3 of particle i (slot k of particle i at slots[k n + i])
@wp.func
def ell_group(slots: wp.array(dtype=wp.int32), n: int, i: int, k: int):
    a = k * n + i
    return wp.vec4i(slots[a], slots[a + n], slots[a + 2 * n], slots[a + 3 * n])


# Slot s (neighbour | class << 24): (other end j, class c), or (0, 0) for an empty slot
@wp.func
def ell_slot_ends(s: int):
    full = s >= 0
    return wp.where(full, s & 0xFFFFFF, 0), wp.where(full, s >> 24, 0)


# (j, c, x_j, v_j) of slot s: the loads of its other end's state (a force's share)
@wp.func
def ell_slot_state(s: int, x: wp.array(dtype=Any), v: wp.array(dtype=Any)):
    j, c = ell_slot_ends(s)
    return j, c, x[j], v[j]


# (j, c, x_j) of slot s (a diagonal block's share)
@wp.func
def ell_slot_position(s: int, x: wp.array(dtype=Any)):
    j, c = ell_slot_ends(s)
    return j, c, x[j]


# acc + share, where slot s holds a spring
@wp.func
def ell_add(s: int, acc: Any, share: Any):
    return wp.where(s >= 0, acc + share, acc)


# The force on i of a spring of class c to j (x_j, v_j loaded)
@wp.func
def ell_force_share(i: int, j: int, c: int, xi: Any, vi: Any, xj: Any, vj: Any, ks: wp.array(dtype=Any),
                    kd: wp.array(dtype=Any), rest: wp.array(dtype=Any)):
    return spring_force(i, j, xi - xj, vi - vj, ks[c], kd[c], rest[c])


# J_s (p_i - p_j) of a spring of class c to j (x_j, p_j loaded): spring_jacobian_times(spring_jacobian(..))
@wp.func
def ell_product_share(i: int, j: int, c: int, xi: Any, vi: Any, pi: Any, xj: Any, pj: Any, v: wp.array(dtype=Any),
                      ks: wp.array(dtype=Any), kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any, kv: Any):
    lh, a, cc = spring_jacobian(i, j, xi - xj, vi, v, ks[c], kd[c], rest[c], kx, kv)
    return spring_jacobian_times(lh, a, cc, pi - pj)


# J_s = c I + (a - c) lh lh^T of a spring of class c to j (x_j loaded)
@wp.func
def ell_diagonal_share(i: int, j: int, c: int, xi: Any, vi: Any, xj: Any, v: wp.array(dtype=Any),
                       ks: wp.array(dtype=Any), kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any, kv: Any):
    lh, a, cc = spring_jacobian(i, j, xi - xj, vi, v, ks[c], kd[c], rest[c], kx, kv)
    return spring_jacobian_matrix(lh, a, cc)


# Both of a spring of class c to j, the geometry once: (J_s (p_i - p_j) with kx, kv; J_s with dkx,
# dkv), the two functions' bits (the same expressions)
@wp.func
def ell_product_diagonal_share(i: int, j: int, c: int, xi: Any, vi: Any, pi: Any, xj: Any, pj: Any,
                               v: wp.array(dtype=Any), ks: wp.array(dtype=Any), kd: wp.array(dtype=Any),
                               rest: wp.array(dtype=Any), kx: Any, kv: Any, dkx: Any, dkv: Any):
    sk = ks[c]
    sd = kd[c]
    r = rest[c]
    a = -(kx * sk + kv * sd)
    da = -(dkx * sk + dkv * sd)
    lh = type(xi)()
    cc = a
    dc = da
    if r != type(sk)(0.0):
        lh, g = spring_direction(i, j, xi - xj, vi, v, r)
        cc = -(kx * sk) * g
        dc = -(dkx * sk) * g
    return spring_jacobian_times(lh, a, cc, pi - pj), spring_jacobian_matrix(lh, da, dc)


# Fast-path particle term on a GPU, ELL layout: slot k of particle i at slots[k n + i] (a warp's
# 32 particles read 32 consecutive ints per slot), one int32 per slot = neighbour | class << 24,
# -1 past the particle's last spring (width padded to whole groups); the slots in CSR (spring)
# order, so the sum is spring_gather's
@wp.func
def spring_gather_ell(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        j0, c0, x0, v0 = ell_slot_state(s[0], x, v)
        j1, c1, x1, v1 = ell_slot_state(s[1], x, v)
        j2, c2, x2, v2 = ell_slot_state(s[2], x, v)
        j3, c3, x3, v3 = ell_slot_state(s[3], x, v)
        acc = ell_add(s[0], acc, ell_force_share(i, j0, c0, xi, vi, x0, v0, ks, kd, rest))
        acc = ell_add(s[1], acc, ell_force_share(i, j1, c1, xi, vi, x1, v1, ks, kd, rest))
        acc = ell_add(s[2], acc, ell_force_share(i, j2, c2, xi, vi, x2, v2, ks, kd, rest))
        acc = ell_add(s[3], acc, ell_force_share(i, j3, c3, xi, vi, x3, v3, ks, kd, rest))
        if s[3] < 0:
            break
    return acc


# The Jacobian product term in the ELL layout: spring_jacobian_product's sums, in the same (spring)
# order
@wp.func
def spring_jacobian_product_ell(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        j0, c0, x0, p0 = ell_slot_state(s[0], x, p)
        j1, c1, x1, p1 = ell_slot_state(s[1], x, p)
        j2, c2, x2, p2 = ell_slot_state(s[2], x, p)
        j3, c3, x3, p3 = ell_slot_state(s[3], x, p)
        acc = ell_add(s[0], acc, ell_product_share(i, j0, c0, xi, vi, pi, x0, p0, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[1], acc, ell_product_share(i, j1, c1, xi, vi, pi, x1, p1, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[2], acc, ell_product_share(i, j2, c2, xi, vi, pi, x2, p2, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[3], acc, ell_product_share(i, j3, c3, xi, vi, pi, x3, p3, v, ks, kd, rest, kx, kv))
        if s[3] < 0:
            break
    return acc


# An experiment (Springs.ell_prefetch = "slots"): spring_gather_ell's sums with only a group's slots
# loaded ahead, each other end's state loaded as its share is computed (fewer registers)
@wp.func
def spring_gather_ell_slots(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        for u in range(wp.static(ELL_GROUP)):
            if s[u] >= 0:
                j, c = ell_slot_ends(s[u])
                acc = acc + ell_force_share(i, j, c, xi, vi, x[j], v[j], ks, kd, rest)
        if s[wp.static(ELL_GROUP - 1)] < 0:
            break
    return acc


# The experiment's product walk (spring_jacobian_product_ell's sums)
@wp.func
def spring_jacobian_product_ell_slots(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        for u in range(wp.static(ELL_GROUP)):
            if s[u] >= 0:
                j, c = ell_slot_ends(s[u])
                acc = acc + ell_product_share(i, j, c, xi, vi, pi, x[j], p[j], v, ks, kd, rest, kx, kv)
        if s[wp.static(ELL_GROUP - 1)] < 0:
            break
    return acc


# The walks one slot at a time (Springs.ell_prefetch = "none", the walks before the groups): each
# slot's loads wait for the previous slot's sum and its `break` test; the same sums
@wp.func
def spring_gather_ell_looped(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(width):
        s = slots[k * n + i]
        if s < 0:
            break
        j, c = ell_slot_ends(s)
        acc = acc + ell_force_share(i, j, c, xi, vi, x[j], v[j], ks, kd, rest)
    return acc


@wp.func
def spring_jacobian_product_ell_looped(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    for k in range(width):
        s = slots[k * n + i]
        if s < 0:
            break
        j, c = ell_slot_ends(s)
        acc = acc + ell_product_share(i, j, c, xi, vi, pi, x[j], p[j], v, ks, kd, rest, kx, kv)
    return acc


@wp.func
def spring_jacobian_diagonal_ell_looped(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    kx: Any,
    kv: Any,
):
    n = x.shape[0]
    acc = wp.diag(type(xi)())
    for k in range(width):
        s = slots[k * n + i]
        if s < 0:
            break
        j, c = ell_slot_ends(s)
        acc = acc + ell_diagonal_share(i, j, c, xi, vi, x[j], v, ks, kd, rest, kx, kv)
    return acc


@wp.func
def spring_jacobian_product_diagonal_ell_looped(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
    dkx: Any,
    dkv: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    diag = wp.diag(type(xi)())
    for k in range(width):
        s = slots[k * n + i]
        if s < 0:
            break
        j, c = ell_slot_ends(s)
        q, d = ell_product_diagonal_share(i, j, c, xi, vi, pi, x[j], p[j], v, ks, kd, rest, kx, kv, dkx, dkv)
        acc = acc + q
        diag = diag + d
    return acc, diag


# The Jacobian diagonal term in the ELL layout: spring_jacobian_diagonal's sums, in the same order
@wp.func
def spring_jacobian_diagonal_ell(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    kx: Any,
    kv: Any,
):
    n = x.shape[0]
    acc = wp.diag(type(xi)())
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        j0, c0, x0 = ell_slot_position(s[0], x)
        j1, c1, x1 = ell_slot_position(s[1], x)
        j2, c2, x2 = ell_slot_position(s[2], x)
        j3, c3, x3 = ell_slot_position(s[3], x)
        acc = ell_add(s[0], acc, ell_diagonal_share(i, j0, c0, xi, vi, x0, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[1], acc, ell_diagonal_share(i, j1, c1, xi, vi, x1, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[2], acc, ell_diagonal_share(i, j2, c2, xi, vi, x2, v, ks, kd, rest, kx, kv))
        acc = ell_add(s[3], acc, ell_diagonal_share(i, j3, c3, xi, vi, x3, v, ks, kd, rest, kx, kv))
        if s[3] < 0:
            break
    return acc


# The product (kx, kv) and diagonal (dkx, dkv) terms in one walk over the ELL slots: their bits
@wp.func
def spring_jacobian_product_diagonal_ell(
    # Model:
    width: int,
    slots: wp.array(dtype=wp.int32),
    ks: wp.array(dtype=Any),
    kd: wp.array(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    p: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    pi: Any,
    kx: Any,
    kv: Any,
    dkx: Any,
    dkv: Any,
):
    n = x.shape[0]
    acc = type(xi)()
    diag = wp.diag(type(xi)())
    for k in range(0, width, wp.static(ELL_GROUP)):
        s = ell_group(slots, n, i, k)
        j0, c0, x0, p0 = ell_slot_state(s[0], x, p)
        j1, c1, x1, p1 = ell_slot_state(s[1], x, p)
        j2, c2, x2, p2 = ell_slot_state(s[2], x, p)
        j3, c3, x3, p3 = ell_slot_state(s[3], x, p)
        q0, d0 = ell_product_diagonal_share(i, j0, c0, xi, vi, pi, x0, p0, v, ks, kd, rest, kx, kv, dkx, dkv)
        q1, d1 = ell_product_diagonal_share(i, j1, c1, xi, vi, pi, x1, p1, v, ks, kd, rest, kx, kv, dkx, dkv)
        q2, d2 = ell_product_diagonal_share(i, j2, c2, xi, vi, pi, x2, p2, v, ks, kd, rest, kx, kv, dkx, dkv)
        q3, d3 = ell_product_diagonal_share(i, j3, c3, xi, vi, pi, x3, p3, v, ks, kd, rest, kx, kv, dkx, dkv)
        acc = ell_add(s[0], acc, q0)
        diag = ell_add(s[0], diag, d0)
        acc = ell_add(s[1], acc, q1)
        diag = ell_add(s[1], diag, d1)
        acc = ell_add(s[2], acc, q2)
        diag = ell_add(s[2], diag, d2)
        acc = ell_add(s[3], acc, q3)
        diag = ell_add(s[3], diag, d3)
        if s[3] < 0:
            break
    return acc, diag

