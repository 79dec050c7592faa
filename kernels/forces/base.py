"""Kernels of the force-object protocol (particledyn/forces/base.py): the CSR gather of element slots."""

from typing import Any

import warp as wp

from ..signatures import INCIDENT_SLOTS, REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# f_i += sum over the element slots incident to particle i (a CSR gather: no atomics, fixed order)
@wp.kernel
@named({**INCIDENT_SLOTS, **REFERENCE})
def gather_incident(
    # Model:
    offsets, slots,
    # State in:
    slot_f: wp.array(dtype=Any),
    # out:
    f_out,
):
    i = wp.tid()
    acc = f_out[i]
    for k in range(offsets[i], offsets[i + 1]):
        acc = acc + slot_f[slots[k]]
    f_out[i] = acc
