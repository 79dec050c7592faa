"""Kernels of the force-object protocol (particledyn/forces/base.py): the CSR gather of element slots."""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# f_i += sum over the element slots incident to particle i (a CSR gather: no atomics, fixed order)
@wp.kernel
def gather_incident(
    # Model:
    offsets: wp.array(dtype=wp.int32),
    slots: wp.array(dtype=wp.int32),
    # State in:
    slot_f: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    acc = f_out[i]
    for k in range(offsets[i], offsets[i + 1]):
        acc = acc + slot_f[slots[k]]
    f_out[i] = acc


# --- the direction of a Jacobian product ---------------------------------------------------------
# A force's Jacobian product term reads the vector it multiplies through direction_at(p, j): p is an
# array, or (the fast path's CG, which forms its next search direction where the product reads it)
# a NextDirection: p_j = z_j + beta p_j, the expression of the CG's direction kernel, so the same bits.


@wp.struct
class NextDirection32:
    z: wp.array(dtype=wp.vec3f)
    p: wp.array(dtype=wp.vec3f)
    beta: wp.float32


@wp.struct
class NextDirection64:
    z: wp.array(dtype=wp.vec3d)
    p: wp.array(dtype=wp.vec3d)
    beta: wp.float64


#: The NextDirection struct per precision name.
NEXT_DIRECTION = {"float32": NextDirection32, "float64": NextDirection64}


# p[j]
@wp.func
def direction_at(p: wp.array(dtype=Any), j: int):
    return p[j]


# z_j + beta p_j
@wp.func
def direction_at(d: NextDirection32, j: int):
    return d.z[j] + d.beta * d.p[j]


# z_j + beta p_j
@wp.func
def direction_at(d: NextDirection64, j: int):
    return d.z[j] + d.beta * d.p[j]
