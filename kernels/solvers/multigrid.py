"""Kernels of the multigrid preconditioner's V-cycle (particledyn/solvers/multigrid.py): products of
BSR matrices of 3x3 blocks with vec3 arrays, one thread per block row summing the row's blocks in
column order (no float atomics: the same bits run after run), and the weighted block-Jacobi smoother.

One level of the V-cycle, for A x = b (x starts at 0):

    pre-smooth:   x = c_1 w D^-1 b,  then for k = 2 .. sweeps  x += c_k w D^-1 (b - A x)
    restrict:     b_c = R (b - A x)               (R = P^T)
    coarse:       x_c = the next level's V-cycle of b_c (the coarsest: x_c = A_c^-1 b_c, dense)
    prolong:      x += P x_c
    post-smooth:  for k = sweeps .. 1  x += c_k w D^-1 (b - A x)

(c_k = 1: weighted block Jacobi; else a Chebyshev smoother's factors.) The same smoother before
and after (each sweep's error factor I - c_k w D^-1 A is self-adjoint in the A inner product, and
they commute), so the V-cycle is a symmetric operator, and definite where the smoother converges
(|prod_k (1 - c_k w lambda)| < 1 on the spectrum of D^-1 A): a preconditioner that keeps CG a
conjugate gradient method.
"""

from typing import Any

import warp as wp

from .. import fused
from ..modules import made_once, one_module
from ..search import lower_bound
from ..signatures import signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


def _indices(prefix: str, *names: str) -> dict:
    """A group of int32 index arrays named ``{prefix}_{name}`` (``prefix`` empty: ``name``)."""
    return {f"{prefix}_{n}" if prefix else n: wp.array(dtype=wp.int32) for n in names}


def _values(*names: str) -> dict:
    """A group of arrays of any type, one per name."""
    return {n: wp.array(dtype=Any) for n in names}


#: A BSR matrix A: row i's blocks values[offsets[i] .. offsets[i+1]], in the sorted columns columns[k].
BSR = {**_indices("", "offsets", "columns"), **_values("values")}

#: The arguments of the V-cycle's row kernels, each written once for its two forms (one thread a row
#: here, a block of threads a row in kernels/solvers/multigrid_rows.py): x = c A y + a x; r = b - A x;
#: one smoother sweep x_out = x + c W (b - A x); the restriction x = P^T y (over P's transposed
#: pattern: column j's blocks blocks[offsets[j] .. offsets[j+1]] of p_values, in the rows rows[k]).
PRODUCT = {"model": BSR, "state": {"y": wp.array(dtype=Any), "c": Any, "a": Any}, "out": _values("x")}
RESIDUAL = {"model": BSR, "state": _values("b", "x"), "out": _values("r_out")}
SMOOTH = {"model": {**BSR, **_values("winv")}, "state": {**_values("b", "x"), "c": Any}, "out": _values("x_out")}
TRANSPOSED_PRODUCT = {"model": {**_indices("", "offsets", "rows", "blocks"), **_values("p_values")},
                      "state": _values("y"), "out": _values("x")}


# (A y)_i = zero + sum over row i's blocks k of A_k y_col(k), in column order (zero: the row's type,
# which is y's only where the blocks are square)
@wp.func
def row_product(offsets: wp.array(dtype=wp.int32), columns: wp.array(dtype=wp.int32), values: wp.array(dtype=Any),
                y: wp.array(dtype=Any), i: int, zero: Any):
    acc = zero
    for k in range(offsets[i], offsets[i + 1]):
        acc = acc + values[k] * y[columns[k]]
    return acc


# x_i = c s + a x_i of a row sum s = (A y)_i   (a = 0: x_i = c s, without reading x_i): the product
# kernels' store, both forms
@wp.func
def store_product(x: wp.array(dtype=Any), i: int, c: Any, a: Any, s: Any):
    q = c * s
    if a != type(a)(0.0):
        q = q + a * x[i]
    x[i] = q


# x_i = c (A y)_i + a x_i   (a = 0: x = c A y, without reading x)
@wp.kernel
@signature(**PRODUCT)
def product(offsets, columns, values, y, c, a, x):
    i = wp.tid()
    store_product(x, i, c, a, row_product(offsets, columns, values, y, i, type(x[i])()))


# r_i = b_i - (A x)_i
@wp.kernel
@signature(**RESIDUAL)
def residual(offsets, columns, values, b, x, r_out):
    i = wp.tid()
    r_out[i] = b[i] - row_product(offsets, columns, values, x, i, type(b[i])())


# x_out_i = x_i + c W_i (b_i - (A x)_i)   (W = w D^-1: one sweep of weighted block Jacobi; c: the
# sweep's own factor, 1 but in a Chebyshev smoother)
@wp.kernel
@signature(**SMOOTH)
def smooth(offsets, columns, values, winv, b, x, c, x_out):
    i = wp.tid()
    x_out[i] = x[i] + c * (winv[i] * (b[i] - row_product(offsets, columns, values, x, i, type(b[i])())))


# x_i = c W_i b_i   (the first sweep, from x = 0)
@wp.kernel
def smooth_from_zero(
    winv: wp.array(dtype=Any),
    b: wp.array(dtype=Any),
    c: Any,
    # out:
    x_out: wp.array(dtype=Any),
):
    i = wp.tid()
    x_out[i] = c * (winv[i] * b[i])


# W_i = w A_ii^-1 (A_ii: row i's block in column i; 0 where the row has none or it is singular)
@wp.kernel
@signature(model={**BSR, "w": Any}, out=_values("winv_out"))
def weighted_inverse_diagonal(offsets, columns, values, w, winv_out):
    i = wp.tid()
    out = type(winv_out[i])()
    for k in range(offsets[i], offsets[i + 1]):
        if columns[k] == i:
            a = values[k]
            if wp.determinant(a) != type(w)(0.0):
                out = w * wp.inverse(a)
    winv_out[i] = out


# out_i = x_i in out's precision (a vector, a matrix or a scalar: the mixed-precision hierarchy's casts)
@wp.kernel
def cast(
    x: wp.array(dtype=Any),
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    out[i] = type(out[i])(x[i])


# z_i = free_i z_i   (the nails' filter on the V-cycle's output)
@wp.kernel
def filter_vector(
    # Model:
    free: wp.array(dtype=Any),
    # out:
    z: wp.array(dtype=Any),
):
    i = wp.tid()
    if free[i] == type(free[i])(0.0):
        z[i] = type(z[i])()


def make_multigrid_cg_kernels(precision, cpu: bool):
    """The kernels that put the V-cycle into the modified PCG (kernels/solvers/cg.py), whose own
    preconditioner is then 0 (its z = 0 is replaced by the V-cycle's z = B r): ``first_direction``
    (after init: p = z, partial sums of r . z), ``dot_rz`` (after each update: partial sums of
    r . z, nothing once the solve stopped) and ``matrix_product`` (the CG's q = S A p by the
    assembled matrix), for one precision and device kind."""
    from . import cg

    k = cg.pcg_kernels(precision, cpu)
    scalar, vec3, partial_sum = precision.scalar, precision.vec3, k.partial_sum

    # p = z;  partial sums of r . z
    @fused.typed_kernel(k.arg_types)
    def first_direction(
        n, r, z,
        # out:
        p_out, rz_part,
    ):
        i = wp.tid()
        rz = scalar(0.0)
        if i < n:
            zi = z[i]
            p_out[i] = zi
            rz = wp.dot(r[i], zi)
        partial_sum(rz, i, rz_part)

    # partial sums of r . z   (nothing once flags[DONE] != RUNNING)
    @fused.typed_kernel(k.arg_types)
    def dot_rz(
        n, flags, r, z,
        # out:
        rz_part,
    ):
        i = wp.tid()
        if flags[cg.DONE] != cg.RUNNING:
            return
        rz = scalar(0.0)
        if i < n:
            rz = wp.dot(r[i], z[i])
        partial_sum(rz, i, rz_part)

    # q = S A p (the assembled matrix, nailed rows 0);  partial sums of p . q   (nothing once stopped)
    @fused.typed_kernel(k.arg_types)
    def matrix_product(
        n, flags,
        # Model:
        offsets: wp.array(dtype=wp.int32),
        columns: wp.array(dtype=wp.int32),
        values: wp.array(dtype=precision.mat33),
        free,
        # State in:
        p,
        # out:
        q_out, pq_part,
    ):
        i = wp.tid()
        if flags[cg.DONE] != cg.RUNNING:
            return
        pq = scalar(0.0)
        if i < n:
            q = vec3()
            if free[i] != scalar(0.0):
                q = row_product(offsets, columns, values, p, i, vec3())
                pq = wp.dot(p[i], q)
            q_out[i] = q
        partial_sum(pq, i, pq_part)

    return first_direction, dot_rz, matrix_product


def multigrid_cg_kernels(precision, cpu: bool):
    """:func:`make_multigrid_cg_kernels`, made once per (precision, device kind), in one module."""
    key = (precision.name, bool(cpu))
    with one_module("multigrid_cg", key):
        return made_once(key, lambda: make_multigrid_cg_kernels(precision, bool(cpu)))


# the position of column c in the sorted columns[lo:hi] (binary search; -1 if absent)
@wp.func
def find_column(columns: wp.array(dtype=wp.int32), lo: int, hi: int, c: int):
    a = lower_bound(columns, lo, hi, c)
    found = -1
    if a < hi:
        if columns[a] == c:
            found = a
    return found


#: The patterns of the factors of a sparse product C = L R: L's row i's blocks l_blocks[l_offsets[i] ..
#: l_offsets[i+1]] of its values, in the columns l_columns[k]; R's rows in BSR order (r_offsets,
#: r_columns: sorted).
FACTORS = {**_indices("l", "offsets", "columns", "blocks"), **_indices("r", "offsets", "columns")}


#: The pattern of a tentative prolongator T: row i's blocks t_offsets[i] .. t_offsets[i+1], in the sorted
#: aggregates (columns) t_columns[k].
T_PATTERN = _indices("t", "offsets", "columns")


def _make_sparse_product(transposed: bool):
    """(product_block, sparse_product_blocks): one block of C = L R and the kernel of all of C on its
    fixed pattern, one thread per block (L's blocks transposed where ``transposed``: the restriction's
    P^T (A P), L's rows then P's columns)."""

    # (L R)_(i, c) = zero + sum over row i's blocks k of L (column j_k) of L_k R_(j_k, c), in L's row
    # order (L_k = l_values[l_blocks[k]], transposed where transposed; R_(j, c) found by binary search
    # in R's sorted row j, 0 where absent)
    def product_block(l_offsets: wp.array(dtype=wp.int32), l_columns: wp.array(dtype=wp.int32),
                      l_blocks: wp.array(dtype=wp.int32), l_values: wp.array(dtype=Any),
                      r_offsets: wp.array(dtype=wp.int32), r_columns: wp.array(dtype=wp.int32),
                      r_values: wp.array(dtype=Any), i: int, c: int, zero: Any):
        acc = zero
        for k in range(l_offsets[i], l_offsets[i + 1]):
            j = l_columns[k]
            m = find_column(r_columns, r_offsets[j], r_offsets[j + 1], c)
            if m >= 0:
                if wp.static(transposed):
                    acc = acc + wp.transpose(l_values[l_blocks[k]]) * r_values[m]
                else:
                    acc = acc + l_values[l_blocks[k]] * r_values[m]
        return acc

    name = "transposed_" if transposed else ""
    block = wp.func(product_block, name=f"{name}product_block")

    # C_s = (L R)_(rows_s, columns_s)   (one thread per block s of C)
    @signature(model={**_indices("c", "rows", "columns"), **FACTORS}, state=_values("l_values", "r_values"),
               out=_values("c_out"))
    def sparse_product_blocks(c_rows, c_columns, l_offsets, l_columns, l_blocks, r_offsets, r_columns, l_values,
                              r_values, c_out):
        s = wp.tid()
        c_out[s] = block(l_offsets, l_columns, l_blocks, l_values, r_offsets, r_columns, r_values, c_rows[s],
                         c_columns[s], type(c_out[s])())

    return block, wp.kernel(sparse_product_blocks, name=f"sparse_{name}product_blocks")


product_block, sparse_product_blocks = _make_sparse_product(False)
_, sparse_transposed_product_blocks = _make_sparse_product(True)


def _make_sparse_product_rows(transposed: bool):
    """The row-wise sparse product C = L R on C's fixed pattern, one thread per row of C (L's blocks
    transposed where ``transposed``): each block's terms in L's row order, as
    :func:`_make_sparse_product`'s, so the same bits; faster on the CPU (each term found once in C's
    row), far less parallel on a GPU (a coarse row sums thousands of terms)."""

    # C_is = sum over row i's blocks k of L (column j_k) of L_k R_(j_k, c_s)   (L_k = values[blocks[k]],
    # transposed if transposed; C on its fixed pattern; one thread per row of C, a fixed order)
    @signature(model={**FACTORS, **_indices("c", "offsets", "columns")}, state=_values("l_values", "r_values"),
               out=_values("c_out"))
    def sparse_product_rows(l_offsets, l_columns, l_blocks, r_offsets, r_columns, c_offsets, c_columns, l_values,
                            r_values, c_out):
        i = wp.tid()
        lo = c_offsets[i]
        hi = c_offsets[i + 1]
        for s in range(lo, hi):
            c_out[s] = type(c_out[s])()
        for k in range(l_offsets[i], l_offsets[i + 1]):
            if wp.static(transposed):
                a = wp.transpose(l_values[l_blocks[k]])
            else:
                a = l_values[l_blocks[k]]
            j = l_columns[k]
            for m in range(r_offsets[j], r_offsets[j + 1]):
                s = find_column(c_columns, lo, hi, r_columns[m])
                c_out[s] = c_out[s] + a * r_values[m]

    return wp.kernel(sparse_product_rows, name="sparse_transposed_product_rows" if transposed else None)


sparse_product_rows = _make_sparse_product_rows(False)
sparse_transposed_product_rows = _make_sparse_product_rows(True)


# P_s = T_(i, c) - W_i (A T)_(i, c)   (i = p_rows_s, c = p_columns_s: the smoothed prolongator
# (I - w D^-1 A) T on the pattern of A T, one thread per block; T_(i, c) = 0 where T has none)
@wp.kernel
@signature(model={**_indices("p", "rows", "columns"), **_indices("a", "offsets", "columns", "blocks"),
                  **T_PATTERN}, state=_values("a_values", "t_values", "winv"),
           out=_values("p_out"))
def smoothed_prolongator_blocks(p_rows, p_columns, a_offsets, a_columns, a_blocks, t_offsets, t_columns, a_values,
                                t_values, winv, p_out):
    s = wp.tid()
    i = p_rows[s]
    c = p_columns[s]
    at = product_block(a_offsets, a_columns, a_blocks, a_values, t_offsets, t_columns, t_values, i, c,
                       type(p_out[s])())
    p = -(winv[i] * at)
    m = find_column(t_columns, t_offsets[i], t_offsets[i + 1], c)
    if m >= 0:
        p = p + t_values[m]
    p_out[s] = p


# x_J = sum over the blocks k of P's column J (rows i_k) of P_k^T y_(i_k)   (the restriction R = P^T,
# as a gather over P's transposed pattern)
@wp.kernel
@signature(**TRANSPOSED_PRODUCT)
def transposed_product(offsets, rows, blocks, p_values, y, x):
    j = wp.tid()
    acc = type(x[j])()
    for k in range(offsets[j], offsets[j + 1]):
        acc = acc + wp.transpose(p_values[blocks[k]]) * y[rows[k]]
    x[j] = acc


# x_J = sum over P's rows i (in order) of P_(i, J)^T y_i   (the restriction as one thread's scatter over P's
# rows: the CPU's form, where a launch is one thread anyway; x_J takes the same terms in the same order as
# transposed_product's gather, rows ascending from zero, so the same bits, without its indirect loads)
@wp.kernel
@signature(model={"n": int, "nc": int, **BSR}, state=_values("y"), out=_values("x"))
def scattered_transposed_product(n, nc, offsets, columns, values, y, x):
    for j in range(nc):
        x[j] = type(x[j])()
    for i in range(n):
        yi = y[i]
        for k in range(offsets[i], offsets[i + 1]):
            c = columns[k]
            x[c] = x[c] + wp.transpose(values[k]) * yi


def make_fine_kernels(ev, jac):
    """The finest level's smoother sweep and residual by the system's matrix-free product (the
    product of the fused implicit step, ``jac.product``: the forces' Jacobian terms and the mass
    term), for one force set: no assembled blocks read in the V-cycle's finest level."""
    J, vec3, scalar, mat33, product = jac.struct, ev.vec3, ev.scalar, jac.mat33, jac.product

    def make(smoothing: bool):
        # smoothing: y_out_i = S_i (y_i + c W_i (b_i - (A y)_i)); else y_out_i = S_i (b_i - (A y)_i), the
        # residual   (A y = M y + kx df/dx y + kv df/dv y, matrix-free; c: the sweep's factor)
        def fine_level(
            # Model:
            mass, free,
            jacobians: J,
            winv: wp.array(dtype=mat33),
            # State in:
            x, v, kx, kv,
            b: wp.array(dtype=vec3),
            y: wp.array(dtype=vec3),
            c: scalar,
            # out:
            y_out: wp.array(dtype=vec3),
        ):
            i = wp.tid()
            out = vec3()
            if free[i] != scalar(0.0):
                yi = y[i]
                r = b[i] - product(jacobians, i, x, v, y, x[i], v[i], yi, kx, kv, mass[i] * yi)
                if wp.static(smoothing):
                    out = yi + c * (winv[i] * r)
                else:
                    out = r
            y_out[i] = out

        return ev.kernel()(fine_level)

    fine_smooth, fine_residual = make(True), make(False)
    return fine_smooth, fine_residual


def fine_kernels(ev, jac):
    """:func:`make_fine_kernels`, made once per (generated evaluation, Jacobian composition) in the open
    group of kernels (kernels/modules.py)."""
    return made_once(("fine", ev.key, jac.key), lambda: make_fine_kernels(ev, jac))


# W_i = w A_ii^+ for 6x6 diagonal blocks (a coarse level's rigid-body unknowns), by the Cholesky
# factorization A_ii = L L^T with a pivot dropped (its row and column of W_i = 0) where less than
# ``drop`` of the unknown's own diagonal survives the elimination (a rotation an aggregate's nodes
# do not span: a line of nodes, or a single node)
@wp.kernel
@signature(model={**BSR, "w": Any, "drop": Any}, out=_values("winv_out"))
def weighted_inverse_diagonal6(offsets, columns, values, w, drop, winv_out):
    i = wp.tid()
    zero = type(w)(0.0)
    a = type(winv_out[i])()
    for k in range(offsets[i], offsets[i + 1]):
        if columns[k] == i:
            a = values[k]
    low = type(a)()   # L, then its inverse's rows kept
    for j in range(6):
        d = a[j, j]
        for k in range(j):
            d = d - low[j, k] * low[j, k]
        if d > drop * a[j, j] and d > zero:
            ljj = wp.sqrt(d)
            low[j, j] = ljj
            for r in range(j + 1, 6):
                e = a[r, j]
                for k in range(j):
                    e = e - low[r, k] * low[j, k]
                low[r, j] = e / ljj
    # inv = L^-1 by forward substitution (a dropped pivot: its row of L^-1 stays 0)
    inv = type(a)()
    for j in range(6):
        if low[j, j] > zero:
            for c in range(j + 1):
                e = type(w)(0.0)
                if c == j:
                    e = type(w)(1.0)
                for k in range(c, j):
                    e = e - low[j, k] * inv[k, c]
                inv[j, c] = e / low[j, j]
    winv_out[i] = w * (wp.transpose(inv) * inv)


# c_a = mean of the members' positions p_m;  rho_a = sqrt(mean of |p_m - c_a|^2 + rho_m^2) (the rms
# distance of the aggregate's finest nodes from c_a; 0 for a single finest node)
@wp.kernel
def aggregate_centroids(
    # Model:
    member_offsets: wp.array(dtype=wp.int32),
    members: wp.array(dtype=wp.int32),
    # State in:
    positions: wp.array(dtype=Any),
    spread: wp.array(dtype=Any),
    # out:
    centroid_out: wp.array(dtype=Any),
    spread_out: wp.array(dtype=Any),
):
    a = wp.tid()
    lo = member_offsets[a]
    hi = member_offsets[a + 1]
    c = type(positions[0])()
    for k in range(lo, hi):
        c = c + positions[members[k]]
    zero = type(spread[0])(0.0)
    count = type(zero)(float(hi - lo))
    if hi > lo:
        c = c / count
    s = zero
    for k in range(lo, hi):
        m = members[k]
        r = positions[m] - c
        s = s + wp.dot(r, r) + spread[m] * spread[m]
    rho = zero
    if s > zero:
        rho = wp.sqrt(s / count)
    centroid_out[a] = c
    spread_out[a] = rho


# 1 / s, 0 where s is 0
@wp.func
def reciprocal_or_zero(s: Any):
    out = type(s)(0.0)
    if s > type(s)(0.0):
        out = type(s)(1.0) / s
    return out


# t with its rows 0-2, columns 3-5 set to -[r]x (u = theta x r: a rotation theta's displacement at r)
@wp.func
def with_rotation_block(t: Any, r: Any):
    u = t
    u[0, 4] = r[2]
    u[0, 5] = -r[1]
    u[1, 3] = -r[2]
    u[1, 5] = r[0]
    u[2, 3] = r[1]
    u[2, 4] = -r[0]
    return u


# T_ia = [I | -[r]x], r = (x_i - c_a) / rho_a: a finest node's 3x6 block of the tentative prolongator
# of its aggregate's rigid-body modes (three translations, three rotations about c_a scaled by rho_a)
@wp.kernel
@signature(model=T_PATTERN, state=_values("positions", "centroid", "spread"), out=_values("t_out"))
def rigid_tentative_fine(t_offsets, t_columns, positions, centroid, spread, t_out):
    i = wp.tid()
    for k in range(t_offsets[i], t_offsets[i + 1]):
        a = t_columns[k]
        r = (positions[i] - centroid[a]) * reciprocal_or_zero(spread[a])
        t = type(t_out[k])()
        one = type(spread[0])(1.0)
        t[0, 0] = one
        t[1, 1] = one
        t[2, 2] = one
        t_out[k] = with_rotation_block(t, r)


# T_ja = [[I, -[r]x], [0, rho_j / rho_a I]], r = (c_j - c_a) / rho_a: a coarse node's 6x6 block (its own
# translation and rotation about c_j carry the rigid-body modes of the aggregate about c_a)
@wp.kernel
@signature(model=T_PATTERN, state=_values("positions", "own_spread", "centroid", "spread"), out=_values("t_out"))
def rigid_tentative_coarse(t_offsets, t_columns, positions, own_spread, centroid, spread, t_out):
    j = wp.tid()
    for k in range(t_offsets[j], t_offsets[j + 1]):
        a = t_columns[k]
        inv = reciprocal_or_zero(spread[a])
        r = (positions[j] - centroid[a]) * inv
        t = type(t_out[k])()
        one = type(spread[0])(1.0)
        g = own_spread[j] * inv
        for d in range(3):
            t[d, d] = one
            t[d + 3, d + 3] = g
        t_out[k] = with_rotation_block(t, r)
