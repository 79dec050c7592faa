"""Gravity kernels (Witkin: f_grav = m G)."""

from typing import Any

import warp as wp

from ..signatures import ENERGY_OUT, ENERGY_STATE, PARTICLE_STATE, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# Fast-path particle term: f_i = m_i G
@wp.func
@signature(model={"g": wp.array(dtype=Any)}, state=PARTICLE_STATE)
def gravity_term(g, i, x, v, xi, vi, m, t):
    return m * g[0]


# e = -m G . x of a particle of mass m at x
@wp.func
def gravity_potential(m: Any, g: Any, x: Any):
    return -(m * wp.dot(g, x))


# e_i = gravity_potential(m_i, G, x_i)  (free particles only; nailed ones add a constant)
@wp.kernel
@signature(model={"mass": wp.array(dtype=Any), "free": wp.array(dtype=Any), "g": wp.array(dtype=Any)},
           state=ENERGY_STATE, out=ENERGY_OUT)
def gravity_energy(mass, free, g, x, e_out):
    i = wp.tid()
    e_out[i] = gravity_potential(mass[i] * free[i], g[0], x[i])
