"""The friction law's shortcut for a particle sliding surely past the step (kernels/colliders.py
friction_over_step): it skips the stop's test, its square root and its unit vector, and changes no result.

Oracle: the law as it was before the shortcut (the stop's test taken at every sliding particle), transcribed
here; both on the same random states, bit for bit, in float32 and float64: states that stop within the step,
slide on past it, are held, or are near the shortcut's bound (s0 around (c + |a_t|) dt, where it must not
decide), and tiny ones (the bound's underflow).
"""

from typing import Any

import numpy as np
import pytest
import warp as wp

from particledyn.kernels.colliders import friction_over_step


# the law with the stop's test at every sliding particle (the transcription: no shortcut)
@wp.func
def friction_every_test(x_on: Any, v_on: Any, x0_on: Any, v0: Any, a0: Any, n: Any, c: Any, dt: Any):
    zero = type(c)(0.0)
    half = type(c)(0.5)
    one = type(c)(1.0)
    v0_t = v0 - wp.dot(v0, n) * n
    a_t = a0 - wp.dot(a0, n) * n
    if wp.dot(v0_t, v0_t) > zero:
        s0 = wp.length(v0_t)
        u = v0_t * (one / s0)
        decel = c - wp.dot(a_t, u)
        if decel > zero and s0 <= decel * dt:
            t_s = s0 / decel
            x_stop = x0_on + (half * t_s) * (v0_t + t_s * (a_t - wp.dot(a_t, u) * u))
            pull = wp.length(a_t)
            if pull <= c:
                return x_stop, type(v0)()
            r = dt - t_s
            w = a_t * (one / pull)
            return x_stop + (half * (pull - c) * r * r) * w, ((pull - c) * r) * w
    elif wp.dot(a_t, a_t) <= c * c:
        return x0_on, type(v0)()
    slide = v0_t + (half * dt) * a_t
    size = wp.length(slide)
    u = type(v0)()
    if size > zero:
        u = slide * (one / size)
    return x_on - (half * c * dt * dt) * u, v_on - (c * dt) * u


@wp.kernel
def both(x_on: wp.array(dtype=Any), v_on: wp.array(dtype=Any), x0_on: wp.array(dtype=Any), v0: wp.array(dtype=Any),
         a0: wp.array(dtype=Any), n: wp.array(dtype=Any), c: wp.array(dtype=Any), dt: wp.array(dtype=Any),
         out: wp.array(dtype=Any, ndim=2)):
    i = wp.tid()
    x, v = friction_over_step(x_on[i], v_on[i], x0_on[i], v0[i], a0[i], n[i], c[i], dt[i])
    xr, vr = friction_every_test(x_on[i], v_on[i], x0_on[i], v0[i], a0[i], n[i], c[i], dt[i])
    out[i, 0] = x
    out[i, 1] = v
    out[i, 2] = xr
    out[i, 3] = vr


def states(count: int, dtype, rng):
    """Random states: normals, tangential velocities whose speed is k (c + |a_t|) dt, k log-spread over 1e-3 .. 1e3
    (around the bound, k in 0.5 .. 3, for a third of them), normal components, pulls, c, dt; one in eight tiny
    (speeds, pulls and dt of 1e-20 and below)."""
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dt = 10.0 ** rng.uniform(-7, -1, count)
    c = 10.0 ** rng.uniform(-2, 3, count)
    pull = rng.normal(size=(count, 3)) * (c * 10.0 ** rng.uniform(-2, 1, count))[:, None]
    a_t = pull - np.sum(pull * n, 1)[:, None] * n
    direction = rng.normal(size=(count, 3))
    direction -= np.sum(direction * n, 1)[:, None] * n
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    k = np.where(rng.uniform(size=count) < 1 / 3, rng.uniform(0.5, 3.0, count), 10.0 ** rng.uniform(-3, 3, count))
    speed = k * (c + np.linalg.norm(a_t, axis=1)) * dt
    v0 = direction * speed[:, None] + n * rng.normal(size=(count, 1)) * speed[:, None]
    a0 = pull + n * (-np.abs(rng.normal(size=(count, 1))) * c[:, None])
    tiny = rng.uniform(size=count) < 1 / 8
    v0[tiny] *= 1e-22
    a0[tiny] *= 1e-22
    c[tiny] *= 1e-22
    x_on = rng.normal(size=(count, 3))
    v_on = v0 + a0 * dt[:, None]
    x0_on = x_on - v0 * dt[:, None]
    return [a.astype(dtype) for a in (x_on, v_on, x0_on, v0, a0, n, c, dt)]


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_sliding_shortcut_changes_no_result(precision):
    dtype, vec3 = (np.float32, wp.vec3f) if precision == "float32" else (np.float64, wp.vec3d)
    rng = np.random.default_rng(7)
    count = 20000
    arrays = states(count, dtype, rng)
    inputs = [wp.array(a, dtype=vec3 if a.ndim == 2 else wp.dtype_from_numpy(dtype), device="cpu") for a in arrays]
    out = wp.zeros((count, 4), dtype=vec3, device="cpu")
    wp.launch(both, dim=count, inputs=inputs, outputs=[out], device="cpu")
    got = out.numpy()
    np.testing.assert_array_equal(got[:, 0], got[:, 2])
    np.testing.assert_array_equal(got[:, 1], got[:, 3])
    # the states cover the law's branches: stopped and held (v = 0), stopped and sliding on, sliding the whole step
    v_ref = got[:, 3]
    held = np.all(v_ref == 0.0, axis=1)
    v0, a0, n, c, dt = arrays[3], arrays[4], arrays[5], arrays[6], arrays[7]
    s0 = np.linalg.norm(v0 - np.sum(v0 * n, 1)[:, None] * n, axis=1)
    assert held.sum() > count // 20 and (~held).sum() > count // 2
    assert np.count_nonzero(~held & (s0 < c * dt)) > 100  # stopped within the step, then slid on from rest
