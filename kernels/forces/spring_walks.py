"""The fast path's walks over a spring set: the CPU's scatter and the GPU's ELL gathers.

Each walk sums the same shares as the reference walks of :mod:`.springs` (Witkin's law and its
Jacobian, written once there), in the same (spring) order, so each gives the reference's bits:

- the CPU (whose launches run on one thread, in order) scatters: each spring is computed once and
  added to both ends (:func:`spring_scatter`; :func:`spring_scatter_group` for spring sets without
  a zero rest length, eight springs an element; :func:`spring_jacobian_scatter` for the Jacobian
  products);
- a GPU gathers over an ELL layout (:func:`spring_gather_ell`, :func:`spring_jacobian_product_ell`,
  :func:`spring_jacobian_diagonal_ell`, :func:`spring_jacobian_product_diagonal_ell`): one thread
  per particle, slot k of particle i at ``slots[k n + i]`` (a warp's 32 particles read 32
  consecutive ints per slot), one int32 per slot = neighbour | class << 24, -1 past the particle's
  last spring, the width padded to whole groups of :data:`ELL_GROUP` slots.

A spring set with more than 127 parameter classes (a cloth built from a mesh: one class per distinct
rest length) walks the same slots with its rest lengths beside them: the slot's class then indexes
(ks, kd) alone and its rest length is ``slot_rest[k n + i]``, in the slots' coalesced layout
(:func:`spring_gather_ell_rest` and the Jacobian walks ``..._ell_rest``: 4 B + one scalar a slot).
The fallback for layouts an int32 slot cannot hold (2^24 particles or more, more than 127 (ks, kd)
pairs) is the reference's CSR walk (:func:`.springs.spring_gather` and its Jacobian terms). docs/performance.md gives the measurements
behind each walk and the ones that were tried and rejected.
"""

from typing import Any

import warp as wp

from .springs import (_EPS_LENGTH, spring_direction, spring_force, spring_force_with_rest,
                      spring_jacobian, spring_jacobian_matrix, spring_jacobian_times, spring_law, spring_unit)
from ..fused import generated_functions
from ..signatures import (DIAGONAL_STATE, JACOBIAN_SCATTER_OUT, JACOBIAN_SCATTER_STATE, PARTICLE_STATE,
                          PRODUCT_DIAGONAL_STATE, PRODUCT_STATE, SCATTER_OUT, SCATTER_STATE, signature)

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

# Spring ends are validated 0 <= a < particle count <= 2^31 - 1: masking with this is the identity on
# them, and it tells the CPU compiler that the index is not negative (Warp's array access otherwise
# adds the wrap of a negative index to every access through it).
_INDEX_MASK = wp.constant(0x7FFFFFFF)


# --- the CPU: each spring once, added to both ends ------------------------------------------------


# Spring e's (ks, kd, r): its own entry params[e] (ends (a, b): one triple per spring)
@wp.func
def spring_parameters(ab: wp.vec2i, params: wp.array(dtype=Any), e: int):
    return params[e]


# Spring e's (ks, kd, r): its class's entry params[c] (ends (a, b, c): one triple per parameter
# class, e.g. a batch world's row of its scaled classes; the same values as the per-spring table)
@wp.func
def spring_parameters(ab: wp.vec3i, params: wp.array(dtype=Any), e: int):  # noqa: F811 (a Warp overload)
    return params[ab[2]]


# Spring e's ends (a, b) (masked: see _INDEX_MASK) and its (ks, kd, r)
@wp.func
def spring_ends(ends: wp.array(dtype=Any), params: wp.array(dtype=Any), e: int):
    ab = ends[e]
    return ab[0] & _INDEX_MASK, ab[1] & _INDEX_MASK, spring_parameters(ab, params, e)


#: The model arrays of the CPU's walks over a spring set: spring e's ends ends[e] ((a, b), or (a, b, class))
#: and its (ks, kd, r) (spring_parameters).
SCATTER_SPRINGS = {"ends": wp.array(dtype=Any), "params": wp.array(dtype=Any)}


def _scatter_term(law, name: str):
    """The CPU's scatter term of a spring set whose springs follow ``law`` (a force function of
    :mod:`.springs`): spring e computed once, f_a += f, f_b -= f."""

    # Fast-path scatter term (CPU): spring e computed once, f_a += f, f_b -= f   (params[e] = (ks, kd, r):
    # one load per spring, where the CPU pays an index computation per array access)
    @wp.func(name=name)
    @signature(model=SCATTER_SPRINGS, state=SCATTER_STATE, out=SCATTER_OUT)
    def scatter(ends, params, e, x, v, t, f):
        a, b, q = spring_ends(ends, params, e)
        fa = law(a, b, x[a] - x[b], v[a] - v[b], q[0], q[1], q[2])
        wp.atomic_add(f, a, fa)  # on the CPU a plain add (one index computation), in launch order
        wp.atomic_sub(f, b, fa)

    return scatter


#: The scatter term of a spring set (Witkin's law, any rest length).
spring_scatter = _scatter_term(spring_force, "spring_scatter")
#: The scatter term of a spring set without a zero rest length (Springs.fused_terms picks it at bind
#: time): spring_scatter's sums without the test of r per spring.
spring_scatter_with_rest = _scatter_term(spring_force_with_rest, "spring_scatter_with_rest")


#: Springs per element of :func:`spring_scatter_group`.
SCATTER_GROUP = 8


# The force on end a of spring e (r != 0) and whether its length is above the fallback's
@wp.func
def spring_share(ends: wp.array(dtype=Any), params: wp.array(dtype=Any), e: int, x: wp.array(dtype=Any),
                 v: wp.array(dtype=Any)):
    a, b, q = spring_ends(ends, params, e)
    l = x[a] - x[b]
    length = wp.length(l)
    return a, b, spring_law(length, spring_unit(l, length), v[a] - v[b], q[0], q[1], q[2]), length > type(length)(
        _EPS_LENGTH)


def _group_term(size: int):
    """The scatter term of a spring set without a zero rest length on the CPU, ``size`` springs an element
    (generated: the group written out, the straight-line code that is the measured gain)."""
    shares = "".join(f"        a{k}, b{k}, f{k}, ok{k} = spring_share(ends, params, {f'e + {k}' if k else 'e'}, x, v)\n"
                     for k in range(size))
    adds = "".join(f"            f[a{k}] = f[a{k}] + f{k}\n            f[b{k}] = f[b{k}] - f{k}\n" for k in range(size))
    source = (f"def spring_scatter_group(count, ends, params, g, x, v, t, f):\n"
              f"    e = g * {size}\n"
              f"    if e + {size} <= count:\n{shares}"
              f"        if {' and '.join(f'ok{k}' for k in range(size))}:\n{adds}"
              f"            return\n"
              f"    for k in range(e, wp.min(e + {size}, count)):\n"
              f"        spring_scatter_with_rest(ends, params, k, x, v, t, f)\n")
    group, = generated_functions(source, ("spring_scatter_group",), {
        "spring_share": spring_share, "spring_scatter_with_rest": spring_scatter_with_rest}, "spring-group", size)
    return wp.func(signature(model={"count": int, **SCATTER_SPRINGS}, state={
        "g": int, "x": wp.array(dtype=Any), "v": wp.array(dtype=Any), "t": Any}, out=SCATTER_OUT)(group))


# The scatter term of a spring set without a zero rest length on the CPU, SCATTER_GROUP springs an
# element: the group's forces (spring_share) in straight-line code (the compiler computes them side by
# side, in SIMD lanes where it can), then, if every length is above the fallback's, added to both ends
# in spring order, so spring_scatter_with_rest's sums, bit for bit; a group with a spring at the
# fallback's length (or the last, short group) goes spring by spring (faster than spring by spring
# throughout: docs/performance.md)
spring_scatter_group = _group_term(SCATTER_GROUP)


# Jacobian scatter term (CPU, whose launches run one thread at a time, in order): spring e computed
# once, acc_a += J_s (p_a - p_b), acc_b -= J_s (p_a - p_b): the gather's sums, in the same (spring)
# order, with the other end's exactly negated terms, so the same bits at half the work
@wp.func
@signature(model=SCATTER_SPRINGS, state=JACOBIAN_SCATTER_STATE, out=JACOBIAN_SCATTER_OUT)
def spring_jacobian_scatter(ends, params, e, x, v, p, kx, kv, acc):
    a, b, q = spring_ends(ends, params, e)
    lh, ca, cc = spring_jacobian(a, b, x[a] - x[b], v[a], v, q[0], q[1], q[2], kx, kv)
    y = spring_jacobian_times(lh, ca, cc, p[a] - p[b])
    acc[a] = acc[a] + y
    acc[b] = acc[b] - y


# --- a GPU: per-particle gathers over the ELL slots -----------------------------------------------
#
# The force and product walks load a group's four slots first (one coalesced load each), then each
# slot's other end as its share is computed; the walks at a step's start (the diagonal alone, and the
# product and diagonal at once), whose registers bound their occupancy, go one slot at a time.

#: Slots per group (ELL widths are padded to whole groups).
ELL_GROUP = 4

#: The model arrays of an ELL walk: the slots' width (a multiple of ELL_GROUP), the slots (slot k of
#: particle i at slots[k n + i]), a class c's (ks[c], kd[c]) and the rest lengths (rest_at's).
ELL_SPRINGS = {"width": int, "slots": wp.array(dtype=wp.int32), "ks": wp.array(dtype=Any),
               "kd": wp.array(dtype=Any), "rest": wp.array(dtype=Any)}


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


# Slot k of particle i: its place a = k n + i in the slots' layout and the slot's int s (-1: no spring)
@wp.func
def ell_slot(slots: wp.array(dtype=wp.int32), n: int, i: int, k: int):
    a = k * n + i
    return a, slots[a]


# Both of a spring (ks, kd, r) = (sk, sd, r) to j, the geometry once: (J_s (p_i - p_j) with kx, kv; J_s
# with dkx, dkv), the two functions' bits (the same expressions as spring_jacobian's)
@wp.func
def spring_product_diagonal(i: int, j: int, xi: Any, vi: Any, pi: Any, xj: Any, pj: Any, v: wp.array(dtype=Any),
                            sk: Any, sd: Any, r: Any, kx: Any, kv: Any, dkx: Any, dkv: Any):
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



# The rest length of a spring of class c in slot a: its class's, rest[c] (rest: one per class)
@wp.func
def class_rest(rest: wp.array(dtype=Any), c: int, a: int):
    return rest[c]


# The rest length of a spring of class c in slot a: its slot's, rest[a] (rest: one per slot, in the
# slots' layout)
@wp.func
def slot_rest(rest: wp.array(dtype=Any), c: int, a: int):
    return rest[a]


# J_s (p_i - p_j) of a spring of class c in slot k + u to j, r = rest[c] (x_j, p_j loaded first)
@wp.func
def ell_product_share(i: int, j: int, c: int, k: int, u: int, n: int, xi: Any, vi: Any, pi: Any,
                      x: wp.array(dtype=Any), p: wp.array(dtype=Any), v: wp.array(dtype=Any), ks: wp.array(dtype=Any),
                      kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any, kv: Any):
    xj = x[j]
    pj = p[j]
    lh, sa, sc = spring_jacobian(i, j, xi - xj, vi, v, ks[c], kd[c], rest[c], kx, kv)
    return spring_jacobian_times(lh, sa, sc, pi - pj)


# J_s (p_i - p_j) of a spring of class c in slot k + u to j, r = rest[(k + u) n + i] (p_j loaded last)
@wp.func
def ell_rest_product_share(i: int, j: int, c: int, k: int, u: int, n: int, xi: Any, vi: Any, pi: Any,
                           x: wp.array(dtype=Any), p: wp.array(dtype=Any), v: wp.array(dtype=Any),
                           ks: wp.array(dtype=Any), kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any,
                           kv: Any):
    lh, sa, sc = spring_jacobian(i, j, xi - x[j], vi, v, ks[c], kd[c], rest[(k + u) * n + i], kx, kv)
    return spring_jacobian_times(lh, sa, sc, pi - p[j])


def _ell_walks(rest_at, product_share, suffix: str):
    """The four GPU walks over the ELL slots (force; Jacobian product, diagonal, both), named
    ``..._ell{suffix}``: the slot loops written once, a spring's rest length given by ``rest_at(rest,
    c, a)`` (:func:`class_rest` or :func:`slot_rest`) and, in the Jacobian product a group of slots at a
    time, by the share ``product_share`` (``ell_[rest_]product_share``: its loads in the order its
    measured code has them)."""

    # The force on i of a spring of class c in slot (k + u) n + i to j (x_j, then v_j loaded), r = rest_at(rest, c,
    # (k + u) n + i) (the grouped walk's share: p, pi, kx, kv unused)
    @wp.func(name=f"ell_force_share{suffix}")
    def force_share(i: int, j: int, c: int, k: int, u: int, n: int, xi: Any, vi: Any, pi: Any, x: wp.array(dtype=Any),
                    p: wp.array(dtype=Any), v: wp.array(dtype=Any), ks: wp.array(dtype=Any), kd: wp.array(dtype=Any),
                    rest: wp.array(dtype=Any), kx: Any, kv: Any):
        return spring_force(i, j, xi - x[j], vi - v[j], ks[c], kd[c], rest_at(rest, c, (k + u) * n + i))

    # (0, J_s = c I + (a - c) lh lh^T) of a spring of class c in slot a to j, (dkx, dkv) its weights (x_j loaded
    # first; the one-slot walk's share: no product)
    @wp.func(name=f"ell_diagonal_share{suffix}")
    def diagonal_share(i: int, j: int, c: int, a: int, xi: Any, vi: Any, pi: Any, x: wp.array(dtype=Any),
                       p: wp.array(dtype=Any), v: wp.array(dtype=Any), ks: wp.array(dtype=Any),
                       kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any, kv: Any, dkx: Any, dkv: Any):
        lh, sa, sc = spring_jacobian(i, j, xi - x[j], vi, v, ks[c], kd[c], rest_at(rest, c, a), dkx, dkv)
        return type(xi)(), spring_jacobian_matrix(lh, sa, sc)

    # (J_s (p_i - p_j) with kx, kv; J_s with dkx, dkv) of a spring of class c in slot a to j (x_j, p_j loaded first)
    @wp.func(name=f"ell_product_diagonal_share{suffix}")
    def product_diagonal_share(i: int, j: int, c: int, a: int, xi: Any, vi: Any, pi: Any, x: wp.array(dtype=Any),
                               p: wp.array(dtype=Any), v: wp.array(dtype=Any), ks: wp.array(dtype=Any),
                               kd: wp.array(dtype=Any), rest: wp.array(dtype=Any), kx: Any, kv: Any, dkx: Any,
                               dkv: Any):
        return spring_product_diagonal(i, j, xi, vi, pi, x[j], p[j], v, ks[c], kd[c], rest_at(rest, c, a), kx, kv,
                                       dkx, dkv)

    def one_by_one(share, name: str):
        """(sum of the vectors, sum of the matrices) of ``share`` over i's ELL slots, a slot at a time (the
        product-diagonal term's arguments)."""

        # (sum, sum) over i's ELL slots of share(i, j, c, a, ...) = (vector, matrix), a slot at a time, in slot
        # (spring) order, up to the first empty slot
        @wp.func(name=name)
        @signature(model=ELL_SPRINGS, state=PRODUCT_DIAGONAL_STATE)
        def walk(width, slots, ks, kd, rest, i, x, v, p, xi, vi, pi, kx, kv, dkx, dkv):
            n = x.shape[0]
            acc = type(xi)()
            diag = wp.diag(type(xi)())
            for k in range(width):
                a, s = ell_slot(slots, n, i, k)
                if s < 0:
                    break
                j, c = ell_slot_ends(s)
                q, d = share(i, j, c, a, xi, vi, pi, x, p, v, ks, kd, rest, kx, kv, dkx, dkv)
                acc = acc + q
                diag = diag + d
            return acc, diag

        return walk

    def grouped(share, name: str):
        """sum over i's ELL slots of ``share`` (a vector), the slots loaded a group at a time (the product term's
        arguments)."""

        # sum over i's ELL slots of share(i, j, c, k, u, ...), the slots loaded ELL_GROUP at a time (-1: no
        # spring), in slot (spring) order
        @wp.func(name=name)
        @signature(model=ELL_SPRINGS, state=PRODUCT_STATE)
        def walk(width, slots, ks, kd, rest, i, x, v, p, xi, vi, pi, kx, kv):
            n = x.shape[0]
            acc = type(xi)()
            for k in range(0, width, wp.static(ELL_GROUP)):
                s = ell_group(slots, n, i, k)
                for u in range(wp.static(ELL_GROUP)):
                    if s[u] >= 0:
                        j, c = ell_slot_ends(s[u])
                        acc = acc + share(i, j, c, k, u, n, xi, vi, pi, x, p, v, ks, kd, rest, kx, kv)
                if s[wp.static(ELL_GROUP - 1)] < 0:
                    break
            return acc

        return walk

    forces = grouped(force_share, f"ell_forces{suffix}")
    # The Jacobian product term on a GPU: sum over i's ELL slots of J_s (p_i - p_j), the slots loaded
    # a group at a time; spring_jacobian_product's sums, in its order
    product = grouped(product_share, f"spring_jacobian_product_ell{suffix}")

    # Fast-path particle term on a GPU: f_i = sum over i's ELL slots of the spring's force, the slots
    # loaded a group at a time (-1: no spring); spring_gather's sums, in its (spring) order
    @wp.func(name=f"spring_gather_ell{suffix}")
    @signature(model=ELL_SPRINGS, state=PARTICLE_STATE)
    def gather(width, slots, ks, kd, rest, i, x, v, xi, vi, m, t):
        return forces(width, slots, ks, kd, rest, i, x, v, x, xi, vi, xi, m, m)

    diagonals = one_by_one(diagonal_share, f"ell_diagonals{suffix}")
    # The product (kx, kv) and diagonal (dkx, dkv) terms in one walk over i's ELL slots, one slot at
    # a time: the two terms' bits
    product_diagonal = one_by_one(product_diagonal_share, f"spring_jacobian_product_diagonal_ell{suffix}")

    # The Jacobian diagonal term on a GPU: sum over i's ELL slots of J_s, one slot at a time;
    # spring_jacobian_diagonal's sums, in its order
    @wp.func(name=f"spring_jacobian_diagonal_ell{suffix}")
    @signature(model=ELL_SPRINGS, state=DIAGONAL_STATE)
    def diagonal(width, slots, ks, kd, rest, i, x, v, xi, vi, kx, kv):
        unused, d = diagonals(width, slots, ks, kd, rest, i, x, v, x, xi, vi, xi, kx, kv, kx, kv)
        return d

    return gather, product, diagonal, product_diagonal


#: The walks of a spring set whose classes hold (ks, kd, r): f_i, J_s p, diag J_s, both.
(spring_gather_ell, spring_jacobian_product_ell, spring_jacobian_diagonal_ell,
 spring_jacobian_product_diagonal_ell) = _ell_walks(class_rest, ell_product_share, "")


# --- a GPU: the ELL walks of spring sets with many rest lengths -----------------------------------
#
# The same slots (neighbour | class << 24), the class indexing (ks, kd) alone, and beside them the
# slot's rest length, slot_rest[k n + i] (coalesced like the slots: a warp's 32 particles read 32
# consecutive scalars), read only for a full slot. The same walks as above (the rest length from
# slot_rest), in the same (spring) order: spring_gather's sums, bit for bit.

#: The walks of a spring set with its rest lengths per slot (the ``rest`` argument: slot_rest).
(spring_gather_ell_rest, spring_jacobian_product_ell_rest, spring_jacobian_diagonal_ell_rest,
 spring_jacobian_product_diagonal_ell_rest) = _ell_walks(slot_rest, ell_rest_product_share, "_rest")
