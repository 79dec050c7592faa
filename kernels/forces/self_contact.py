"""Cloth self-contact: particle-particle repulsion within a thickness, gathered per particle.

Each thread sums the forces on its own particle from the neighbours a ``wp.HashGrid`` finds within
the thickness (no atomics: each pair is computed by both of its particles, deterministic), leaving
out the particles it is joined to by a spring (a CSR list of its spring neighbours).
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})


# the grid's points: x in float32 (a wp.HashGrid holds vec3f)
@wp.kernel
def positions_f32(
    # State in:
    x: wp.array(dtype=Any),
    # out:
    points_out: wp.array(dtype=wp.vec3f),
):
    i = wp.tid()
    points_out[i] = wp.vec3f(x[i])


# f_i += sum over neighbours j within h, not spring-joined to i: k (h - |r|) r / |r|, r = x_i - x_j
@wp.kernel
def self_contact_forces(
    # Model:
    grid: wp.uint64,
    thickness: Any,
    stiffness: Any,
    joined_start: wp.array(dtype=wp.int32),
    joined: wp.array(dtype=wp.int32),
    free: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    points: wp.array(dtype=wp.vec3f),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    if free[i] == type(thickness)(0.0):
        return
    xi = x[i]
    f = type(xi)()
    query = wp.hash_grid_query(grid, points[i], wp.float32(thickness))
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j == i:
            continue
        r = xi - x[j]
        d = wp.length(r)
        if d >= thickness or d == type(thickness)(0.0):
            continue
        skip = int(0)
        for s in range(joined_start[i], joined_start[i + 1]):
            if joined[s] == j:
                skip = 1
        if skip == 0:
            f = f + (stiffness * (thickness - d) / d) * r
    f_out[i] = f_out[i] + f
