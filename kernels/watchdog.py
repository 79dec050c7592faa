"""Kernels of the watchdog (particledyn/watchdog.py): the blow-up criterion and the kernels that apply it.

The reference path checks the state between steps (:data:`find_blown_up`, from
``system.check_finite``); the fused step kernels check each particle as they write it
(:func:`blew_up`) and raise a device flag (:func:`raise_flag`) that the stepper reads once per run.
One criterion serves both: a state component that is NaN, infinite or beyond the limit.
"""

from typing import Any

import warp as wp

from .signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: The watchdog flag's value while nothing blew up (and the "no particle" of the reference check).
NO_BLOWUP = 2**31 - 1


# The watchdog's criterion: a state component that is NaN, infinite or beyond limit (NaN fails every
# comparison). The reference watchdog and the fused step kernels both use it.
@wp.func
def blew_up(x: Any, v: Any, limit: Any):
    return not (wp.abs(x[0]) <= limit and wp.abs(x[1]) <= limit and wp.abs(x[2]) <= limit
                and wp.abs(v[0]) <= limit and wp.abs(v[1]) <= limit and wp.abs(v[2]) <= limit)


# The watchdog: bad_out[0] = the smallest free particle whose state blew up (nailed ones do not move)
@wp.kernel
@named(REFERENCE)
def find_blown_up(
    # Model:
    free,
    # State in:
    x, v, limit,
    # out:
    bad_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if free[i] != type(free[i])(0.0) and blew_up(x[i], v[i], limit):
        wp.atomic_min(bad_out, 0, i)


# flag = (the first bad step, the smallest bad particle in it): integer atomics, deterministic
@wp.func
def raise_flag(flag: wp.array(dtype=wp.int32), step: int, i: int):
    wp.atomic_min(flag, 0, step)
    wp.atomic_min(flag, 1, i)


# x_out[i] = x1, v_out[i] = v1: particle i's end of a step, its watchdog's flag (the step clock[1], i) raised
# if the state blew up
@wp.func
def store_checked(i: int, x1: Any, v1: Any, limit: Any, clock: wp.array(dtype=wp.float64),
                  flag: wp.array(dtype=wp.int32),
                  x_out: wp.array(dtype=Any), v_out: wp.array(dtype=Any)):
    if blew_up(x1, v1, limit):
        raise_flag(flag, int(clock[1]), i)
    x_out[i] = x1
    v_out[i] = v1


# x_out[w, i] = x1, v_out[w, i] = v1: store_checked in world w of a batch (its flag row w, its clock row w)
@wp.func
def store_world_checked(w: int, i: int, x1: Any, v1: Any, limit: Any, clock: wp.array2d(dtype=wp.float64),
                        flag: wp.array2d(dtype=wp.int32), x_out: wp.array2d(dtype=Any), v_out: wp.array2d(dtype=Any)):
    if blew_up(x1, v1, limit):
        raise_flag(flag[w], int(clock[w, 1]), i)
    x_out[w, i] = x1
    v_out[w, i] = v1
