"""Mouse-spring kernel (Witkin's interactive "Drag": a damped zero-rest spring to the cursor)."""

from typing import Any

import warp as wp

from ..signatures import PARTICLE_STATE, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# The mouse spring's force on the grabbed particle p: -ks (x_p - c) - kd v_p
@wp.func
def mouse_force(target: wp.array(dtype=Any), ks_kd: wp.array(dtype=Any), xp: Any, vp: Any):
    return -ks_kd[0] * (xp - target[0]) - ks_kd[1] * vp


# Fast-path particle term: the force above on particle i if it is the grabbed one, else 0
@wp.func
@signature(model={"particle": wp.array(dtype=wp.int32), "target": wp.array(dtype=Any),
                  "ks_kd": wp.array(dtype=Any)}, state=PARTICLE_STATE)
def mouse_term(particle, target, ks_kd, i, x, v, xi, vi, m, t):
    if i != particle[0]:
        return type(xi)()
    return mouse_force(target, ks_kd, xi, vi)


# Reference kernel: f_p += the mouse force, for the grabbed particle p (one thread; none when p < 0)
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
    f_out[p] = f_out[p] + mouse_force(target, ks_kd, x[p], v[p])
