"""Kernels of the particle system (particledyn/system.py): the three phases of Witkin's derivative
loop, the nailed-particle filter, the input check of a state and the kinetic energy (the
watchdog's kernels are in kernels/watchdog.py).

All kernels are generic over precision (float32 / float64); literals are cast with
``type(x)(...)`` so that one source serves both.
"""

from typing import Any

import warp as wp

from .signatures import REFERENCE, named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Phase 1, "clear forces": f_i = 0
@wp.kernel
def clear_forces(
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    f_out[i] = type(f_out[i])()


# Phase 3, "gather": [xdot, vdot]_i = [v_i, f_i / m_i]; nailed particles (free = 0) get exactly 0,
# whatever force acts on them
@wp.kernel
@named(REFERENCE)
def gather(
    # Model:
    inv_mass, free,
    # State in:
    v, f,
    # out:
    xdot_out, vdot_out,
):
    i = wp.tid()
    if free[i] == type(free[i])(0.0):
        xdot_out[i] = type(v[i])()
        vdot_out[i] = type(v[i])()
    else:
        xdot_out[i] = v[i]
        vdot_out[i] = f[i] * inv_mass[i]


# a_i = f_i / m_i for free particles, 0 for nailed ones
@wp.kernel
@named(REFERENCE)
def accelerations(
    # Model:
    inv_mass, free,
    # State in:
    f,
    # out:
    a_out,
):
    i = wp.tid()
    a_out[i] = f[i] * (inv_mass[i] * free[i])


# v_i = 0 for the nailed particles listed in idx
@wp.kernel
def zero_at(
    idx: wp.array(dtype=wp.int32),
    # out:
    v_out: wp.array(dtype=Any),
):
    k = wp.tid()
    v_out[idx[k]] = type(v_out[0])()


# Input check (set_state): bad_out[0] = smallest index of a component that is not finite or exceeds limit
@wp.kernel
@named(REFERENCE)
def find_nonfinite(
    # Model:
    limit,
    # State in:
    y,
    # out:
    bad_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    a = y[i]
    if not wp.isfinite(a) or wp.abs(a) > limit:
        wp.atomic_min(bad_out, 0, i)


# Kinetic energy per particle: e_i = 1/2 m_i |v_i|^2
@wp.kernel
@named(REFERENCE)
def kinetic_energy(
    mass, free, v,
    # out:
    e_out,
):
    i = wp.tid()
    e_out[i] = type(mass[i])(0.5) * mass[i] * free[i] * wp.dot(v[i], v[i])
