"""Viscous drag kernels (Witkin: f_drag = -k_drag v)."""

from typing import Any

import warp as wp


# f_i += -k_drag v_i
@wp.kernel
def drag_forces(
    # Model:
    k_drag: wp.array(dtype=Any),
    # State in:
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    f_out[i] = f_out[i] - k_drag[0] * v[i]
