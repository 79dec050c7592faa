"""State kernels: the three phases of Witkin's derivative loop and phase-space vector arithmetic.

All kernels are generic over precision (float32 / float64); literals are cast with
``type(x)(...)`` so that one source serves both.
"""

from typing import Any

import warp as wp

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
def gather(
    # Model:
    inv_mass: wp.array(dtype=Any),
    free: wp.array(dtype=Any),
    # State in:
    v: wp.array(dtype=Any),
    f: wp.array(dtype=Any),
    # out:
    xdot_out: wp.array(dtype=Any),
    vdot_out: wp.array(dtype=Any),
):
    i = wp.tid()
    if free[i] == type(free[i])(0.0):
        xdot_out[i] = type(v[i])()
        vdot_out[i] = type(v[i])()
    else:
        xdot_out[i] = v[i]
        vdot_out[i] = f[i] * inv_mass[i]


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


# out = a + h * b
@wp.kernel
def axpy(
    a: wp.array(dtype=Any),
    b: wp.array(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    out[i] = a[i] + h * b[i]


# RK4: out = y + h/6 (k1 + 2 k2 + 2 k3 + k4)
@wp.kernel
def rk4_combine(
    y: wp.array(dtype=Any),
    k1: wp.array(dtype=Any),
    k2: wp.array(dtype=Any),
    k3: wp.array(dtype=Any),
    k4: wp.array(dtype=Any),
    h: Any,
    # out:
    out: wp.array(dtype=Any),
):
    i = wp.tid()
    two = type(h)(2.0)
    out[i] = y[i] + (h / type(h)(6.0)) * (k1[i] + two * k2[i] + two * k3[i] + k4[i])


# Symplectic Euler and velocity Verlet, on the v and x halves of a flat state.
# kick: v += h vdot
@wp.kernel
def kick(
    vdot: wp.array(dtype=Any),
    h: Any,
    # out:
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    v_out[i] = v_out[i] + h * vdot[i]


# drift: x += h v   (nailed particles have v = 0 and stay exactly put)
@wp.kernel
def drift(
    v: wp.array(dtype=Any),
    h: Any,
    # out:
    x_out: wp.array(dtype=Any),
):
    i = wp.tid()
    x_out[i] = x_out[i] + h * v[i]


# Symplectic Euler, both halves in one pass: v += h vdot; x += h v   (on the flat x and v halves)
@wp.kernel
def kick_drift(
    vdot: wp.array(dtype=Any),
    h: Any,
    # out:
    x_out: wp.array(dtype=Any),
    v_out: wp.array(dtype=Any),
):
    i = wp.tid()
    v1 = v_out[i] + h * vdot[i]
    v_out[i] = v1
    x_out[i] = x_out[i] + h * v1


# v_i = 0 for the nailed particles listed in idx
@wp.kernel
def zero_at(
    idx: wp.array(dtype=wp.int32),
    # out:
    v_out: wp.array(dtype=Any),
):
    k = wp.tid()
    v_out[idx[k]] = type(v_out[0])()


# Watchdog: bad_out[0] = smallest index of a component that is not finite or exceeds limit
@wp.kernel
def find_nonfinite(
    y: wp.array(dtype=Any),
    limit: Any,
    # out:
    bad_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    a = y[i]
    if not wp.isfinite(a) or wp.abs(a) > limit:
        wp.atomic_min(bad_out, 0, i)


# Kinetic energy per particle: e_i = 1/2 m_i |v_i|^2
@wp.kernel
def kinetic_energy(
    mass: wp.array(dtype=Any),
    free: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    # out:
    e_out: wp.array(dtype=Any),
):
    i = wp.tid()
    e_out[i] = type(mass[i])(0.5) * mass[i] * free[i] * wp.dot(v[i], v[i])
