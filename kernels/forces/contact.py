"""Self-contact kernels: particle-particle repulsion within a thickness, found through a hash grid.

Each particle gathers the pairs it is in (no atomics). The pair forces are summed in 64-bit fixed
point, so the sum does not depend on the order in which the grid visits neighbours (which depends
on where each particle was when the grid was last built): the force is a function of the current
positions alone, the same bits whatever the rebuild schedule, and the reference and fast paths agree
bit for bit where their arithmetic is the same.
"""

from typing import Any

import warp as wp

from ..search import lower_bound
from ..signatures import ENERGY_OUT, PARTICLE_STATE, REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: The largest fixed-point magnitude of one pair's force component (2^46 quanta: 64 times the
#: largest elastic pair force k h; larger values, reachable only through damping, are clamped), so
#: 2^17 pairs on one particle sum without overflow.
PAIR_LIMIT = float(2**46)
#: Quanta per largest elastic pair force k h (a resolution of 2^-40 k h).
QUANTA = float(2**40)

#: The self-contact kernels' vocabulary (kernels/signatures.py's ``named``): each name one thing in every
#: kernel and term that takes it. A particle term's state (PARTICLE_STATE: i, x, v, xi, vi, m, t); the pair
#: law's h, k, c (``thickness``, ``stiffness``, ``damping``) and fixed-point scales (``to_fixed``,
#: ``from_fixed``); the sorted exclusion lists (``excl_offsets``, ``excl``); Warp's hash grid (``grid``,
#: ``radius``); the cell table (``inv_width`` the inverse cell width, ``mask``, ``cell_start``, ``sorted_ids``,
#: ``x_sorted``) and the lists' ``capacity``; the rebuild test's build positions ``x_ref``, fan (``n``
#: elements over ``threads`` threads), displacements' box (``lo``, ``hi``), bound ``limit2`` and outputs;
#: the reference kernels' forces ``f_out`` and energies ``e_out``.
CONTACT = {**PARTICLE_STATE, "f_out": REFERENCE["f_out"], **ENERGY_OUT,
           **dict.fromkeys(("x_ref", "lo", "hi", "x_sorted", "lo_out", "hi_out", "r2_out", "shift_out", "centers",
                            "centers_out", "r0", "rc", "r0_out", "rc_out", "lo_in", "hi_in", "r0_in", "rc_in",
                            "r2_in"), wp.array(dtype=Any)),
           **dict.fromkeys(("excl_offsets", "excl", "cell_start", "sorted_ids", "flag_out"), wp.array(dtype=wp.int32)),
           **dict.fromkeys(("thickness", "stiffness", "damping", "radius", "inv_width", "limit2"), Any),
           **dict.fromkeys(("to_fixed", "from_fixed"), wp.float64), "grid": wp.uint64,
           **dict.fromkeys(("n", "threads", "mask", "capacity"), int)}


# excluded(i, j) = j in excl[offsets[i] : offsets[i+1]] (a sorted list: outside its first..last at once,
# else bisection)
@wp.func
def excluded(offsets: wp.array(dtype=wp.int32), excl: wp.array(dtype=wp.int32), i: int, j: int):
    lo = offsets[i]
    end = offsets[i + 1]
    first = int(-1)
    last = int(-1)
    if end > lo:
        first = excl[lo]
        last = excl[end - 1]
    found = False
    if j >= first and j <= last and end > lo:
        b = lower_bound(excl, lo, end, j)
        if b < end:
            if excl[b] == j:
                found = True
    return found


# excluded_hashed(head, j) = j in i's exclusion list, head = (a, mask low, mask high, o) (SelfContact's
# hashed_exclusions): slot s = the top 6 bits of the 32-bit product j a; j is excluded iff bit s of the mask is set
# and hashed[o + the mask's bits below s] = j (one load at most, none for most candidates that are not excluded);
# a = 0: bisection of the sorted list excl[o : offsets[i + 1]]
@wp.func
def excluded_hashed(head: wp.vec4i, hashed: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32),
                    excl: wp.array(dtype=wp.int32), i: int, j: int):
    found = False
    a = wp.uint32(head[0])
    if a != wp.uint32(0):
        s = (wp.uint32(j) * a) >> wp.uint32(26)
        mask = (wp.uint64(wp.uint32(head[2])) << wp.uint64(32)) | wp.uint64(wp.uint32(head[1]))
        bit = wp.uint64(1) << wp.uint64(s)
        if (mask & bit) != wp.uint64(0):
            if hashed[head[3] + wp.bit_count(mask & (bit - wp.uint64(1)))] == j:
                found = True
    else:  # (the list's start from the head, not offsets[i] again: fewer registers under the search's cap)
        end = offsets[i + 1]
        b = lower_bound(excl, head[3], end, j)
        if b < end:
            if excl[b] == j:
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


# q_ij = quantize(f_ij) componentwise if j != i, |x_i - x_j| < h and (unless the caller's list has left
# them out already: check = False) j is not excluded for i; else 0
@wp.func
@named(CONTACT)
def pair_quanta(
    i,
    j: int,
    xi, vi, x, v, thickness, stiffness, damping, to_fixed,
    check: bool,
    excl_offsets, excl,
):
    q = wp.vec3l(wp.int64(0), wp.int64(0), wp.int64(0))
    if j != i:
        xj = x[j]
        dx = xi - xj
        if wp.dot(dx, dx) < thickness * thickness:
            joined = False
            if check:
                joined = excluded(excl_offsets, excl, i, j)
            if not joined:
                f = contact_pair(i, j, xi, xj, vi, v[j], thickness, stiffness, damping)
                q = wp.vec3l(quantize(f[0], to_fixed), quantize(f[1], to_fixed), quantize(f[2], to_fixed))
    return q


# f = q * from_fixed componentwise, in the state's vector type (the fixed-point sum back in newtons)
@wp.func
def from_quanta(q: wp.vec3l, from_fixed: wp.float64, like: Any, m: Any):
    return type(like)(type(m)(wp.float64(q[0]) * from_fixed), type(m)(wp.float64(q[1]) * from_fixed),
                      type(m)(wp.float64(q[2]) * from_fixed))


# Reference particle term: f_i = sum_{j found by Warp's hash grid} pair_quanta(i, j) * from_fixed
@wp.func
@named(CONTACT)
def self_contact_term(
    # Model:
    grid, thickness, radius, stiffness, damping, to_fixed, from_fixed, excl_offsets, excl,
    # State in:
    i, x, v, xi, vi, m, t,
):
    q = wp.vec3l(wp.int64(0), wp.int64(0), wp.int64(0))
    query = wp.hash_grid_query(grid, xi, radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        q = q + pair_quanta(i, j, xi, vi, x, v, thickness, stiffness, damping, to_fixed, True, excl_offsets, excl)
    return from_quanta(q, from_fixed, xi, m)


# (floor(x / w), floor(y / w), floor(z / w)): the unwrapped cell coordinates of a point
@wp.func
def home_cell(xi: Any, inv_width: Any):
    return wp.vec3i(int(wp.floor(xi[0] * inv_width)), int(wp.floor(xi[1] * inv_width)), int(wp.floor(xi[2] * inv_width)))


#: The row hash's multipliers (large primes: the rows (c_y, c_z) spread over the table).
ROW_HASH_Y = 73856093
ROW_HASH_Z = 19349663
#: The search's reach in cells, a little over one (the rows and cells trimmed by it are a superset of those
#: within one cell width, whatever the rounding; the distance test is exact).
REACH = 1.01


# key = (c_x + (c_y P_y xor c_z P_z)) & mask in 32-bit unsigned arithmetic (a row of cells consecutive in x is
# consecutive in the table; the rows are hashed over it)
@wp.func
def cell_key(cx: int, cy: int, cz: int, mask: int):
    row = (wp.uint32(cy) * wp.uint32(ROW_HASH_Y)) ^ (wp.uint32(cz) * wp.uint32(ROW_HASH_Z))
    return int((wp.uint32(cx) + row) & wp.uint32(mask))


# gap = max(c - u, u - (c + 1), 0): the distance in cells from coordinate u (in cells) to the slab of cell c
@wp.func
def slab_gap(u: Any, c: int):
    return wp.max(wp.max(type(u)(c) - u, u - type(u)(c + 1)), type(u)(0.0))


# (lo, hi): the cells c_x of row (c_y, c_z) that meet the ball of radius REACH cells around u = x / w, within
# one cell of u's (hi < lo: the row misses the ball): the ball's half-chord r along x, r^2 = REACH^2 - g_y^2 - g_z^2,
# reaches the cell before u's where f^2 < r^2 and the one after where (1 - f)^2 <= r^2 (f = u_x - floor(u_x): no root)
@wp.func
def row_span(u: Any, home: wp.vec3i, cy: int, cz: int):
    gy = slab_gap(u[1], cy)
    gz = slab_gap(u[2], cz)
    r2 = type(u[0])(REACH * REACH) - gy * gy - gz * gz
    lo = int(0)
    hi = int(-1)
    if r2 > type(u[0])(0.0):
        f = u[0] - type(u[0])(home[0])
        g = type(u[0])(1.0) - f
        lo = home[0]
        hi = home[0]
        if f * f < r2:
            lo = home[0] - 1
        if g * g <= r2:
            hi = home[0] + 1
    return wp.vec2i(lo, hi)


# (k0, k1, k2, k3): the sorted particles of the cells lo..hi of row (c_y, c_z) are k in [k0, k1) and [k2, k3)
# (two ranges where the row's keys wrap past the table's end; start = the dense cell starts, mask + 2 of them;
# none unless lo <= hi <= lo + 2)
@wp.func
def row_ranges(lo: int, hi: int, cy: int, cz: int, mask: int, start: wp.array(dtype=wp.int32)):
    first = cell_key(lo, cy, cz, mask)
    last = first + hi - lo
    r = wp.vec4i(0, 0, 0, 0)
    if hi >= lo and hi - lo <= 2:  # (at most three cells: a non-finite position reads nothing out of range)
        if last <= mask:
            r = wp.vec4i(start[first], start[last + 1], 0, 0)
        else:
            r = wp.vec4i(start[first], start[mask + 1], start[0], start[last - mask])
    return r


# in_row = (floor(y / w), floor(z / w)) == (c_y, c_z): a candidate found through its own row, not an alias
# (another row hashed onto the same keys: each particle is taken once)
@wp.func
def in_row(xk: Any, inv_width: Any, cy: int, cz: int):
    return int(wp.floor(xk[1] * inv_width)) == cy and int(wp.floor(xk[2] * inv_width)) == cz


# Fast-path particle term: f_i = sum over i's neighbour list (the partners within h + margin at the last
# build, excluded pairs left out) of pair_quanta(i, j) * from_fixed; a particle whose list overflowed
# (count > capacity) walks the 27 cells around x_i - shift in the table built with the list (every partner within h
# is there while every particle is within margin / 2 of where it was built plus the shift; the rows untrimmed:
# fewer registers in the step), each candidate taken through its own row (its position at the build)
@wp.func
@named(CONTACT)
def self_contact_list_term(
    # Model:
    thickness, inv_width, stiffness, damping, to_fixed, from_fixed, excl_offsets, excl, mask, cell_start, sorted_ids,
    x_sorted,
    partners: wp.array(dtype=wp.int32),
    partner_count: wp.array(dtype=wp.int32),
    capacity,
    shift: wp.array(dtype=Any),
    # State in:
    i, x, v, xi, vi, m, t,
):
    q = wp.vec3l(wp.int64(0), wp.int64(0), wp.int64(0))
    count = partner_count[i]
    if count <= capacity:
        base = i * capacity
        for c in range(count):
            q = q + pair_quanta(i, partners[base + c], xi, vi, x, v, thickness, stiffness, damping, to_fixed,
                                False, excl_offsets, excl)
    else:
        home = home_cell(xi - shift[0], inv_width)
        for cz in range(home[2] - 1, home[2] + 2):  # (bounds known at run time: loops, not 9 unrolled copies)
            for cy in range(home[1] - 1, home[1] + 2):
                r = row_ranges(home[0] - 1, home[0] + 1, cy, cz, mask, cell_start)
                for kk in range(r[0], r[1] + r[3] - r[2]):
                    k = kk
                    if kk >= r[1]:
                        k = kk - r[1] + r[2]
                    if in_row(x_sorted[k], inv_width, cy, cz):
                        q = q + pair_quanta(i, sorted_ids[k], xi, vi, x, v, thickness, stiffness, damping,
                                            to_fixed, True, excl_offsets, excl)
    return from_quanta(q, from_fixed, xi, m)


# y_i = x_i + s (v_i - c) (the build's positions: x led by s, the lead time, along the velocity's departure from
# c, the velocities' box's center), key_i = cell_key(floor(y_i / w)), rank_i = particle i's place among its cell's
# (an integer atomic on the cell's count, zeroed before: a counting sort's first pass; on a GPU the order within a
# cell may vary between runs, the cells' counts not); count_i = 0 (the partner search's counters)
@wp.kernel
@named(CONTACT)
def bin_points(
    # Model:
    inv_width, mask,
    lead: wp.array(dtype=Any),
    lead_velocity: wp.array(dtype=Any),
    # State in:
    x, v,
    # out:
    keys_out: wp.array(dtype=wp.int32),
    rank_out: wp.array(dtype=wp.int32),
    cell_count_out: wp.array(dtype=wp.int32),
    x_ref_out: wp.array(dtype=Any),
    count_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    count_out[i] = 0
    y = x[i]
    if lead[0] != type(lead[0])(0.0):  # (s = 0: y = x exactly, whatever v holds)
        y = y + lead[0] * (v[i] - lead_velocity[0])
    home = home_cell(y, inv_width)
    key = cell_key(home[0], home[1], home[2], mask)
    keys_out[i] = key
    rank_out[i] = wp.atomic_add(cell_count_out, key, 1)
    x_ref_out[i] = y


# The counting sort's last pass (cell_start = the exclusive scan of the cells' counts: cell c's particles from
# start_c, start_cells = n): particle i to place k = start[key_i] + rank_i in cell order, its id, key and position
# (x_sorted_k = (y_i, 0), 4 components: a candidate's one aligned load) stored there; its cell's count back to 0
# for the next build (the same 0 from each of the cell's particles: every count is 0 again, no pass over the table)
@wp.kernel
def scatter_sorted(
    # Model:
    keys: wp.array(dtype=wp.int32),
    rank: wp.array(dtype=wp.int32),
    cell_start: wp.array(dtype=wp.int32),
    # State in:
    x: wp.array(dtype=Any),
    # out:
    ids_out: wp.array(dtype=wp.int32),
    keys_out: wp.array(dtype=wp.int32),
    x_sorted_out: wp.array(dtype=Any),
    cell_count_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    key = keys[i]
    cell_count_out[key] = 0
    k = cell_start[key] + rank[i]
    ids_out[k] = i
    keys_out[k] = key
    y = x[i]
    x_sorted_out[k] = type(x_sorted_out[0])(y[0], y[1], y[2], type(y[0])(0.0))


# flag = 0; shift = 0; centers = 0 (the lists hold as built: see drift_decision); builds += 1 (one thread)
@wp.func
def remember(flag_out: wp.array(dtype=wp.int32), shift_out: wp.array(dtype=Any), centers_out: wp.array(dtype=Any),
             builds_out: wp.array(dtype=wp.int32)):
    flag_out[0] = 0
    shift_out[0] = type(shift_out[0])()
    centers_out[0] = type(shift_out[0])()
    centers_out[1] = type(shift_out[0])()
    builds_out[0] = builds_out[0] + 1


#: The partner search's CUDA register cap (sm_90: 6 blocks of 256 an SM, 20 bytes spilled; uncapped it takes 48,
#: 5 blocks)
PARTNER_REGISTERS = 40


# claim(i, j): j appended to i's list and i to j's (each slot = the list's count, counted by an integer atomic;
# beyond capacity only counted: count > capacity marks the overflow); both atomics issued before either slot is
# used (two round trips overlapped, not one after the other)
@wp.func
def claim(i: int, j: int, capacity: int, partners_out: wp.array(dtype=wp.int32), count_out: wp.array(dtype=wp.int32)):
    slot_i = wp.atomic_add(count_out, i, 1)
    slot_j = wp.atomic_add(count_out, j, 1)
    if slot_i < capacity:
        partners_out[i * capacity + slot_i] = j
    if slot_j < capacity:
        partners_out[j * capacity + slot_j] = i


# candidate k (sorted) of particle i: put in both lists if |x_i - x_k| < cutoff, found through its own row (c_y, c_z)
# and not excluded
@wp.func
def pair_candidate(i: int, k: int, xi: Any, cutoff: Any, inv_width: Any, cy: int, cz: int, head: wp.vec4i,
                   hashed: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32), excl: wp.array(dtype=wp.int32),
                   sorted_ids: wp.array(dtype=wp.int32), x_sorted: wp.array(dtype=Any), capacity: int,
                   partners_out: wp.array(dtype=wp.int32), count_out: wp.array(dtype=wp.int32)):
    xk = x_sorted[k]
    dx = wp.vector(xi[0] - xk[0], xi[1] - xk[1], xi[2] - xk[2])
    if wp.dot(dx, dx) < cutoff * cutoff:
        if in_row(xk, inv_width, cy, cz):
            j = sorted_ids[k]
            if not excluded_hashed(head, hashed, offsets, excl, i, j):
                claim(i, j, capacity, partners_out, count_out)


# Each pair i, j != i, not excluded, with |x_i - x_j| < cutoff (= the cell width) appended to both lists by the one
# of them first in cell order: thread t (the t-th particle in cell order, i = sorted_ids[t]) tests the candidates k > t
# in the cells of the 3 x 3 rows around x_i that meet the ball of REACH cells (each row one or two contiguous ranges
# of the sorted particles; a row whose cells' keys all precede i's own holds no k > t and is not read), their
# positions read in cell order; each pair's two ends found by the same test (the distance's bits are the same
# either way, the rows and the exclusions symmetric). count_i = the partners (more than capacity: the term then walks
# the cells; count_out zeroed before, by bin_points); a list's order is the order its slots were claimed in, its
# content the same whatever the order (the term sums its pairs in fixed point). A warp's particles share their cells,
# so it reads few distinct rows' ranges and candidates. Thread 0 also marks the build (remember)
@wp.kernel(cuda_max_registers=PARTNER_REGISTERS)
@named(CONTACT)
def gather_partners(
    # Model:
    cutoff: Any,
    inv_width, mask, capacity, excl_offsets, excl,
    excl_heads: wp.array(dtype=wp.vec4i),
    excl_hashed: wp.array(dtype=wp.int32),
    cell_start, sorted_ids,
    # State in (x_sorted[k] = (x[sorted_ids[k]], 0)):
    x_sorted,
    keys: wp.array(dtype=wp.int32),
    # out:
    partners_out: wp.array(dtype=wp.int32),
    count_out: wp.array(dtype=wp.int32),
    flag_out, shift_out, centers_out,
    builds_out: wp.array(dtype=wp.int32),
):
    t = wp.tid()
    if t == 0:
        remember(flag_out, shift_out, centers_out, builds_out)
    i = sorted_ids[t]
    p = x_sorted[t]
    xi = wp.vector(p[0], p[1], p[2])
    own = keys[t]
    u = xi * inv_width
    home = wp.vec3i(int(wp.floor(u[0])), int(wp.floor(u[1])), int(wp.floor(u[2])))
    head = excl_heads[i]
    for cz in range(home[2] - 1, home[2] + 2):  # (bounds known at run time: loops, not 9 unrolled copies)
        for cy in range(home[1] - 1, home[1] + 2):
            # (a row whose keys all precede i's holds no k > t: skipped before its span, then once trimmed)
            if cell_key(home[0] - 1, cy, cz, mask) + 2 >= own:
                span = row_span(u, home, cy, cz)
                if cell_key(span[0], cy, cz, mask) + span[1] - span[0] >= own:
                    r = row_ranges(span[0], span[1], cy, cz, mask, cell_start)
                    for k in range(wp.max(r[0], t + 1), r[1]):
                        pair_candidate(i, k, xi, cutoff, inv_width, cy, cz, head, excl_hashed, excl_offsets, excl,
                                       sorted_ids, x_sorted, capacity, partners_out, count_out)
                    for k in range(wp.max(r[2], t + 1), r[3]):  # (the part of a row wrapped past the table's end)
                        pair_candidate(i, k, xi, cutoff, inv_width, cy, cz, head, excl_hashed, excl_offsets, excl,
                                       sorted_ids, x_sorted, capacity, partners_out, count_out)


# Reference "accumulate" kernel: f_i += self_contact_term(i)
@wp.kernel
@named(CONTACT)
def self_contact_forces(
    # Model:
    grid, thickness, radius, stiffness, damping, to_fixed, from_fixed, excl_offsets, excl,
    # State in:
    x, v, t,
    # out:
    f_out,
):
    i = wp.tid()
    f_out[i] = f_out[i] + self_contact_term(grid, thickness, radius, stiffness, damping, to_fixed, from_fixed,
                                            excl_offsets, excl, i, x, v, x[i], v[i], type(thickness)(0.0), t)


# e_i = 1/2 sum_{pairs of i as above} 1/2 k (h - d)^2   (each pair's energy split between its ends)
@wp.kernel
@named(CONTACT)
def self_contact_energy(
    # Model:
    grid, thickness, radius, stiffness, excl_offsets, excl,
    # State in:
    x,
    # out:
    e_out,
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


#: Elements each thread of a range pass's first launch folds (strided: side by side across threads).
RANGE_FAN = 8
#: Threads a block of the range passes on CUDA (each block's values folded by tile reductions, so a fold is two
#: launches whatever the particle count: the blocks' partial values, then one block folds those; on the CPU a
#: block is one thread).
RANGE_BLOCK = 256
#: The lead time's share of the margin: a build's positions are the particles' led by at most LEAD * margin / 2
#: from the velocities' box's center (a little under 1: the lists hold at the build whatever the rounding).
LEAD = 0.9


# The element thread t of a range pass folds k-th: e = t + k threads, clamped to the last, n - 1 (n >= 1: a
# fold of min and max takes an element twice as once, so the loads need no bounds test and are issued ahead)
@wp.func
def fan_element(t: int, k: int, threads: int, n: int):
    return wp.min(t + k * threads, n - 1)


# A block's componentwise (min lo, max hi) (every thread of the block reaches it: a tile reduction; exact, in
# any order)
@wp.func
def block_box(lo: Any, hi: Any):
    return (wp.tile_reduce(wp.min, wp.tile(lo, preserve_type=True))[0],
            wp.tile_reduce(wp.max, wp.tile(hi, preserve_type=True))[0])


# A block's largest r (as block_box; r >= 0 or +inf: no NaN reaches it)
@wp.func
def block_max(r: Any):
    return wp.tile_max(wp.tile(r))[0]


# The empty box (lo = +inf, hi = -inf: min / max's identities) of vectors like d
@wp.func
def empty_box(d: Any):
    big = type(d[0])(wp.inf)
    return type(d)(big, big, big), type(d)(-big, -big, -big)


# The box of everything (a NaN or an infinity seen: the lists are rebuilt, the lead is 0)
@wp.func
def whole_box(d: Any):
    big = type(d[0])(wp.inf)
    return type(d)(-big, -big, -big), type(d)(big, big, big)


# (lo, hi, r0, rc)_out[t] = lo, hi, r0, rc: a drift range's four parts stored at t
@wp.func
def store_range(t: int, lo: Any, hi: Any, r0: Any, rc: Any, lo_out: wp.array(dtype=Any), hi_out: wp.array(dtype=Any),
                r0_out: wp.array(dtype=Any), rc_out: wp.array(dtype=Any)):
    lo_out[t] = lo
    hi_out[t] = hi
    r0_out[t] = r0
    rc_out[t] = rc


# Block b of the drift pass (a tiled launch, ``threads`` threads in all): thread t = b B + j folds D_e = x_e -
# x_ref_e over e = fan_element(t, k), k < RANGE_FAN: lo, hi = componentwise min, max; r0 = max |D_e|^2; rc =
# max |D_e - c|^2 about c = 2 c_1 - c_2, the displacements' box's center extrapolated from the last two
# evaluations' (centers) (a NaN or an infinity in D: lo = -inf, hi = +inf, r0 = rc = +inf, so the lists are
# rebuilt); the block's values folded (block_box, block_max) and stored at b; one block (the launch's only):
# drift_decision of the result
@wp.kernel
@named(CONTACT)
def drift_range(
    # Model:
    n, threads, centers, limit2,
    margin2: Any,
    ball2: Any,
    # State in:
    x, x_ref,
    # out:
    lo_out, hi_out, r0_out, rc_out, flag_out, shift_out, centers_out,
):
    b, j = wp.tid()
    t = b * wp.block_dim() + j
    c = type(centers[0][0])(2.0) * centers[0] - centers[1]
    lo, hi = empty_box(c)
    r0 = type(c[0])(0.0)
    rc = r0
    bound2 = type(r0)(1.0e30)
    bad = False
    for k in range(wp.static(RANGE_FAN)):
        e = fan_element(t, k, threads, n)
        d = x[e] - x_ref[e]
        d2 = wp.dot(d, d)
        if not (d2 <= bound2):
            bad = True
        lo = wp.min(lo, d)
        hi = wp.max(hi, d)
        r0 = wp.max(r0, d2)
        rc = wp.max(rc, wp.dot(d - c, d - c))
    if bad:
        lo, hi = whole_box(c)
        r0 = type(r0)(wp.inf)
        rc = r0
    lo, hi = block_box(lo, hi)
    r0 = block_max(r0)
    rc = block_max(rc)
    if j == 0:
        store_range(b, lo, hi, r0, rc, lo_out, hi_out, r0_out, rc_out)
        if threads == wp.block_dim():  # (one block: it decides)
            drift_decision(limit2, margin2, ball2, lo, hi, r0, rc, flag_out, shift_out, centers_out)


# One block folds the n blocks' drift ranges (componentwise min of lo_in, max of hi_in, max of r0_in, rc_in),
# stores the result at 0 and decides (drift_decision)
@wp.kernel
@named(CONTACT)
def fold_drift(
    # Model:
    n, limit2,
    margin2: Any,
    ball2: Any,
    # State in:
    lo_in, hi_in, r0_in, rc_in,
    # out:
    lo_out, hi_out, r0_out, rc_out, flag_out, shift_out, centers_out,
):
    _b, j = wp.tid()
    lo, hi = empty_box(lo_in[0])
    r0 = type(lo[0])(0.0)
    rc = r0
    for e in range(j, n, wp.block_dim()):  # (the four in one loop: 3 % of a step faster than a loop each)
        lo = wp.min(lo, lo_in[e])
        hi = wp.max(hi, hi_in[e])
        r0 = wp.max(r0, r0_in[e])
        rc = wp.max(rc, rc_in[e])
    lo, hi = block_box(lo, hi)
    r0 = block_max(r0)
    rc = block_max(rc)
    if j == 0:
        store_range(0, lo, hi, r0, rc, lo_out, hi_out, r0_out, rc_out)
        drift_decision(limit2, margin2, ball2, lo, hi, r0, rc, flag_out, shift_out, centers_out)


# The lists hold (flag = 0) where every displacement D_i since the build lies within margin / 2 of one point s
# (then |D_i - D_j| <= margin for every pair, and no pair farther than h + margin apart at the build is within
# h now), s = shift (the build's grid then holds every particle within margin / 2 of x - s: the overflow walk's
# cells): s = 0 (r0 <= (margin / 2)^2: the Verlet-list skin test), s = c the box's center (|hi - lo|^2 <=
# margin^2), s = c' = 2 c_1 - c_2 the extrapolated center (rc <= ball2, a little under (margin / 2)^2: c' is
# rounded); else the flag is set (the
# ball about c next, then a rebuild). centers = (c, c_1): the box's centers at this evaluation and the last.
@wp.func
def drift_decision(limit2: Any, margin2: Any, ball2: Any, lo: Any, hi: Any, r0: Any, rc: Any,
                   flag_out: wp.array(dtype=wp.int32), shift_out: wp.array(dtype=Any), centers_out: wp.array(dtype=Any)):
    half = type(limit2)(0.5)
    c = half * (lo + hi)
    predicted = type(limit2)(2.0) * centers_out[0] - centers_out[1]
    r = hi - lo
    flag_out[0] = 0
    if r0 <= limit2:
        shift_out[0] = type(c)()
    elif wp.dot(r, r) <= margin2:
        shift_out[0] = c
    elif rc <= ball2:
        shift_out[0] = predicted
    else:
        flag_out[0] = 1
    centers_out[1] = centers_out[0]
    centers_out[0] = c


# Block b of the velocity pass (as drift_range): lo, hi = componentwise min, max of v_e over e = fan_element(t, k),
# k < RANGE_FAN (a NaN or an infinity: lo = -inf, hi = +inf, so the lead time is 0), the block's folded and stored
# at b; one block: lead_decision of the result
@wp.kernel
@named(CONTACT)
def velocity_range(
    # Model:
    n, threads,
    margin: Any,
    # State in:
    v,
    # out:
    lo_out, hi_out,
    lead_out: wp.array(dtype=Any),
    lead_velocity_out: wp.array(dtype=Any),
):
    b, j = wp.tid()
    t = b * wp.block_dim() + j
    lo, hi = empty_box(v[0])
    bound2 = type(margin)(1.0e30)
    bad = False
    for k in range(wp.static(RANGE_FAN)):
        u = v[fan_element(t, k, threads, n)]
        if not (wp.dot(u, u) <= bound2):
            bad = True
        lo = wp.min(lo, u)
        hi = wp.max(hi, u)
    if bad:
        lo, hi = whole_box(lo)
    lo, hi = block_box(lo, hi)
    if j == 0:
        lo_out[b] = lo
        hi_out[b] = hi
        if threads == wp.block_dim():
            lead_decision(margin, lo, hi, lead_out, lead_velocity_out)


# s = LEAD margin / |hi - lo| (0 where the velocities' box [lo, hi] is a point or not finite), c = (lo + hi) / 2:
# y_i = x_i + s (v_i - c) is within LEAD margin / 2 of x_i, and |(y_i - x_i) - (y_j - x_j)| <= LEAD margin for
# every pair (so the lists built from y hold at x); for motion at the build's velocities the pairs' spread
# since it, s |v_i - v_j| at first, shrinks to 0 at time s, and the lists hold to about 2 s, twice as long as
# lists built from x
@wp.func
def lead_decision(margin: Any, lo: Any, hi: Any, lead_out: wp.array(dtype=Any), lead_velocity_out: wp.array(dtype=Any)):
    r = hi - lo
    diag = wp.length(r)
    s = type(margin)(0.0)
    c = type(r)()
    if diag > type(margin)(0.0) and diag <= type(margin)(1.0e30):
        s = type(margin)(LEAD) * margin / diag
        c = type(margin)(0.5) * (lo + hi)
    lead_out[0] = s
    lead_velocity_out[0] = c


# One block folds the n blocks' velocity boxes, stores the result at 0 and sets the lead (lead_decision)
@wp.kernel
@named(CONTACT)
def fold_range(
    # Model:
    n,
    margin: Any,
    # State in:
    lo_in,
    hi_in,
    # out:
    lo_out, hi_out,
    lead_out: wp.array(dtype=Any),
    lead_velocity_out: wp.array(dtype=Any),
):
    _b, j = wp.tid()
    lo, hi = empty_box(lo_in[0])
    for e in range(j, n, wp.block_dim()):
        lo = wp.min(lo, lo_in[e])
        hi = wp.max(hi, hi_in[e])
    lo, hi = block_box(lo, hi)
    if j == 0:
        lo_out[0] = lo
        hi_out[0] = hi
        lead_decision(margin, lo, hi, lead_out, lead_velocity_out)


# Block b of the spread pass (as drift_range): r2 = max of |D_e - c|^2, D_e = x_e - x_ref_e, c = (lo + hi) / 2
# the center of the displacements' box, over e = fan_element(t, k), k < RANGE_FAN (a NaN or an infinity:
# +inf, so the lists are rebuilt), the block's folded and stored at b; one block: settle_decision of the result
@wp.kernel
@named(CONTACT)
def displacement_spread(
    # Model:
    n, threads, lo, hi, limit2,
    # State in:
    x, x_ref,
    # out:
    r2_out, flag_out, shift_out,
):
    b, j = wp.tid()
    t = b * wp.block_dim() + j
    half = type(lo[0][0])(0.5)
    c = half * (lo[0] + hi[0])
    r2 = type(half)(0.0)
    bad = False
    for k in range(wp.static(RANGE_FAN)):
        e = fan_element(t, k, threads, n)
        d = x[e] - x_ref[e] - c
        d2 = wp.dot(d, d)
        if not (d2 <= type(r2)(1.0e30)):
            bad = True
        r2 = wp.max(r2, d2)
    if bad:
        r2 = type(r2)(wp.inf)
    r2 = block_max(r2)
    if j == 0:
        r2_out[b] = r2
        if threads == wp.block_dim():
            settle_decision(limit2, c, r2, flag_out, shift_out)


# One block folds the n blocks' largest r2_in, stores it at 0 and decides (settle_decision about the box's center
# (lo + hi) / 2)
@wp.kernel
@named(CONTACT)
def fold_max(
    # Model:
    n, lo, hi, limit2,
    # State in:
    r2_in,
    # out:
    r2_out, flag_out, shift_out,
):
    _b, j = wp.tid()
    r2 = type(limit2)(0.0)
    for e in range(j, n, wp.block_dim()):
        r2 = wp.max(r2, r2_in[e])
    r2 = block_max(r2)
    if j == 0:
        r2_out[0] = r2
        settle_decision(limit2, type(lo[0][0])(0.5) * (lo[0] + hi[0]), r2, flag_out, shift_out)


# Every D_i within margin / 2 of the box's center c (r2 = max |D_i - c|^2 <= limit2 = (margin / 2)^2): then
# |D_i - D_j| <= margin for every pair (a ball, tighter than the box's diagonal where the displacements spread
# along more than one axis), the lists hold: flag = 0, shift = c. Else the flag stays (rebuild).
@wp.func
def settle_decision(limit2: Any, c: Any, r2: Any, flag_out: wp.array(dtype=wp.int32), shift_out: wp.array(dtype=Any)):
    if r2 <= limit2:
        flag_out[0] = 0
        shift_out[0] = c
