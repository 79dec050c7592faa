"""Searches in sorted int32 arrays: the one bisection that the self-contact kernels (a particle's excluded
partners, the cell table) and the multigrid's sparse products (a row's columns) share."""

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# lower_bound(a, lo, hi, value) = the first k in [lo, hi) with a[k] >= value (hi if none; a[lo:hi] sorted):
# bisection
@wp.func
def lower_bound(a: wp.array(dtype=wp.int32), lo: int, hi: int, value: int):
    b = lo
    e = hi
    while b < e:
        m = (b + e) // 2
        if a[m] < value:
            b = m + 1
        else:
            e = m
    return b
