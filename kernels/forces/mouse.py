"""Mouse-spring kernel (Witkin's interactive "Drag": a damped zero-rest spring to the cursor)."""

from typing import Any

import warp as wp

from ..signatures import PARTICLE_STATE, REFERENCE, named, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: The mouse spring's model: the grabbed particle (particle[0]; -1: none), the cursor target[0] [m], the
#: stiffness and damping ks_kd = (ks [N/m], kd [N s/m]).
MOUSE = {"particle": wp.array(dtype=wp.int32), "target": wp.array(dtype=Any), "ks_kd": wp.array(dtype=Any)}


# The mouse spring's force on the grabbed particle p: -ks (x_p - c) - kd v_p
@wp.func
def mouse_force(target: wp.array(dtype=Any), ks_kd: wp.array(dtype=Any), xp: Any, vp: Any):
    return -ks_kd[0] * (xp - target[0]) - ks_kd[1] * vp


# Fast-path particle term: the force above on particle i if it is the grabbed one, else 0
@wp.func
@signature(model=MOUSE, state=PARTICLE_STATE)
def mouse_term(particle, target, ks_kd, i, x, v, xi, vi, m, t):
    if i != particle[0]:
        return type(xi)()
    return mouse_force(target, ks_kd, xi, vi)


# Reference kernel: f_p += the mouse force, for the grabbed particle p (one thread; none when p < 0)
@wp.kernel
@named({**MOUSE, **REFERENCE})
def mouse_spring_force(
    # Model:
    particle, target, ks_kd,
    # State in:
    x, v,
    # out:
    f_out,
):
    p = particle[0]
    if p < 0:
        return
    f_out[p] = f_out[p] + mouse_force(target, ks_kd, x[p], v[p])
