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
