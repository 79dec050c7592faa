"""Self-contact kernels: particle-particle repulsion within a thickness, found through a hash grid.

Each particle gathers the pairs it is in (no atomics). The pair forces are summed in 64-bit fixed
point, so the sum does not depend on the order in which the grid visits neighbours (which depends
on where each particle was when the grid was last built): the force is a function of the current
positions alone, the same bits whatever the rebuild schedule, and the reference and fast paths agree
bit for bit where their arithmetic is the same.
"""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: The largest fixed-point magnitude of one pair's force component (2^46 quanta: 64 times the
#: largest elastic pair force k h; larger values, reachable only through damping, are clamped), so
#: 2^17 pairs on one particle sum without overflow.
PAIR_LIMIT = float(2**46)
#: Quanta per largest elastic pair force k h (a resolution of 2^-40 k h).
QUANTA = float(2**40)


# excluded(i, j) = j in excl[offsets[i] : offsets[i+1]] (a sorted list: bisection)
@wp.func
def excluded(offsets: wp.array(dtype=wp.int32), excl: wp.array(dtype=wp.int32), i: int, j: int):
    lo = offsets[i]
    end = offsets[i + 1]
    hi = end
    while lo < hi:
        mid = (lo + hi) // 2
        if excl[mid] < j:
            lo = mid + 1
        else:
            hi = mid
    found = False
    if lo < end:
        if excl[lo] == j:
            found = True
    return found


# f_ij = [k (h - d) - c (v_ij . n)] n,  n = (x_i - x_j)/d,  d = |x_i - x_j| < h  (coincident: n = +-y by index)
@wp.func
def contact_pair(i: int, j: int, xi: Any, xj: Any, vi: Any, vj: Any, h: Any, k: Any, c: Any):
    dx = xi - xj
    d = wp.length(dx)
    zero = type(h)(0.0)
    n = type(xi)(zero, zero, zero)
    if d > zero:
        n = dx / d
    else:
        s = type(h)(1.0)
        if i < j:
            s = type(h)(-1.0)
        n = type(xi)(zero, s, zero)
    return (k * (h - d) - c * wp.dot(vi - vj, n)) * n


# q = round(clamp(f * to_fixed, -PAIR_LIMIT, PAIR_LIMIT)) as an int64 (the fixed-point quanta of f)
@wp.func
def quantize(f: Any, to_fixed: wp.float64):
    limit = wp.float64(PAIR_LIMIT)
    return wp.int64(wp.round(wp.clamp(wp.float64(f) * to_fixed, -limit, limit)))


# Fast-path particle term: f_i = sum_{j found by the grid, j != i, not excluded, |x_i - x_j| < h} f_ij,
# summed in fixed point (to_fixed quanta per newton, from_fixed = 1 / to_fixed)
@wp.func
def self_contact_term(
    # Model:
    grid: wp.uint64,
    thickness: Any,
    radius: Any,
    stiffness: Any,
    damping: Any,
    to_fixed: wp.float64,
    from_fixed: wp.float64,
    excl_offsets: wp.array(dtype=wp.int32),
    excl: wp.array(dtype=wp.int32),
    # State in:
    i: int,
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    xi: Any,
    vi: Any,
    m: Any,
    t: Any,
):
    h2 = thickness * thickness
    qx = wp.int64(0)
    qy = wp.int64(0)
    qz = wp.int64(0)
    query = wp.hash_grid_query(grid, xi, radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j != i:
            xj = x[j]
            dx = xi - xj
            if wp.dot(dx, dx) < h2:
                if not excluded(excl_offsets, excl, i, j):
                    f = contact_pair(i, j, xi, xj, vi, v[j], thickness, stiffness, damping)
                    qx = qx + quantize(f[0], to_fixed)
                    qy = qy + quantize(f[1], to_fixed)
                    qz = qz + quantize(f[2], to_fixed)
    return type(xi)(type(m)(wp.float64(qx) * from_fixed), type(m)(wp.float64(qy) * from_fixed),
                    type(m)(wp.float64(qz) * from_fixed))


# Reference "accumulate" kernel: f_i += self_contact_term(i)
@wp.kernel
def self_contact_forces(
    # Model:
    grid: wp.uint64,
    thickness: Any,
    radius: Any,
    stiffness: Any,
    damping: Any,
    to_fixed: wp.float64,
    from_fixed: wp.float64,
    excl_offsets: wp.array(dtype=wp.int32),
    excl: wp.array(dtype=wp.int32),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    f_out[i] = f_out[i] + self_contact_term(grid, thickness, radius, stiffness, damping, to_fixed, from_fixed,
                                            excl_offsets, excl, i, x, v, x[i], v[i], type(thickness)(0.0), t)


# e_i = 1/2 sum_{pairs of i as above} 1/2 k (h - d)^2   (each pair's energy split between its ends)
@wp.kernel
def self_contact_energy(
    # Model:
    grid: wp.uint64,
    thickness: Any,
    radius: Any,
    stiffness: Any,
    excl_offsets: wp.array(dtype=wp.int32),
    excl: wp.array(dtype=wp.int32),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    e_out: wp.array(dtype=Any),
):
    i = wp.tid()
    xi = x[i]
    e = type(thickness)(0.0)
    query = wp.hash_grid_query(grid, xi, radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j != i:
            d = wp.length(xi - x[j])
            if d < thickness:
                if not excluded(excl_offsets, excl, i, j):
                    e = e + type(thickness)(0.25) * stiffness * (thickness - d) * (thickness - d)
    e_out[i] = e


# flag = 1 unless |x_i - x_ref_i|^2 <= limit^2 for every particle (a NaN, e.g. a grid built from a
# blown-up state that the watchdog rolled back, counts as moved; a plain store of 1: no atomics needed)
@wp.kernel
def moved_beyond(
    # Model:
    limit2: Any,
    # State in:
    x: wp.array(dtype=Any),
    x_ref: wp.array(dtype=Any),
    # out:
    flag_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    d = x[i] - x_ref[i]
    if not (wp.dot(d, d) <= limit2):
        flag_out[0] = 1


# x_ref_i = x_i (the positions the grid was built from); flag = 0
@wp.kernel
def remember_build(
    # State in:
    x: wp.array(dtype=Any),
    # out:
    x_ref_out: wp.array(dtype=Any),
    flag_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    x_ref_out[i] = x[i]
    if i == 0:
        flag_out[0] = 0
