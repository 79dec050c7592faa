"""Mouse-spring kernel (Witkin's interactive "Drag": a damped zero-rest spring to the cursor)."""

from typing import Any

import warp as wp

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# f_p += -ks (x_p - c) - kd v_p   for the grabbed particle p and cursor c (one thread; none when p < 0)
@wp.kernel
def mouse_spring_force(
    # Model:
    particle: wp.array(dtype=wp.int32),
    target: wp.array(dtype=Any),
    ks_kd: wp.array(dtype=Any),
    # State in:
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    # out:
    f_out: wp.array(dtype=Any),
):
    p = particle[0]
    if p < 0:
        return
    f_out[p] = f_out[p] - ks_kd[0] * (x[p] - target[0]) - ks_kd[1] * v[p]
