"""The plane response's shortcuts (kernels/colliders.py), each changing no result:

- friction_over_step: a particle sliding surely past the step skips the stop's test (its square root and its
  unit vector);
- respond_to_plane_resting (the shapes' plane response): a particle pushed in and heading in slowly enough that it surely comes to rest skips the
  bounce (its square root and division).

Oracle: the laws as they were before the shortcuts (the stop's test at every sliding particle; the bounce
before every rest test), transcribed here; both on the same random states, bit for bit, in float32 and
float64: states on either side of each shortcut's bounds and far from them, and tiny ones.
"""

from typing import Any

import numpy as np
import pytest
import warp as wp

from particledyn.kernels.colliders import friction_over_step, plane_bounce, respond_to_plane_resting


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


# the plane response with the bounce before every rest test (the transcription: no shortcut)
@wp.func
def respond_every_bounce(xi: Any, vi: Any, x0: Any, v0: Any, a0: Any, p: Any, n: Any, e: Any, mu: Any, eps: Any,
                         eps_v: Any, dt: Any):
    zero = type(dt)(0.0)
    d = wp.dot(xi - p, n)
    vn = wp.dot(vi, n)
    d0 = wp.dot(x0 - p, n)
    a = wp.dot(a0, n)
    d_new, vn_new = plane_bounce(d, vn, d0, a, e, eps, dt)
    rest = a < zero and d_new < eps and wp.abs(vn_new) < eps_v - a * dt
    if rest:
        d_new = zero
        vn_new = zero
    x_new = xi + (d_new - d) * n
    v_new = vi + (vn_new - vn) * n
    if rest and mu > zero:
        return friction_over_step(x_new, v_new, x0 + (zero - d0) * n, v0, a0, n, -mu * a, dt)
    return x_new, v_new


@wp.kernel
def both_responses(x: wp.array(dtype=Any), v: wp.array(dtype=Any), x0: wp.array(dtype=Any), v0: wp.array(dtype=Any),
                   a0: wp.array(dtype=Any), n: wp.array(dtype=Any), e: wp.array(dtype=Any), mu: wp.array(dtype=Any),
                   dt: wp.array(dtype=Any), eps: Any, eps_v: Any, out: wp.array(dtype=Any, ndim=2)):
    i = wp.tid()
    p = type(x[i])()
    xa, va = respond_to_plane_resting(x[i], v[i], x0[i], v0[i], a0[i], p, n[i], e[i], mu[i], eps, eps_v, dt[i])
    xb, vb = respond_every_bounce(x[i], v[i], x0[i], v0[i], a0[i], p, n[i], e[i], mu[i], eps, eps_v, dt[i])
    out[i, 0] = xa
    out[i, 1] = va
    out[i, 2] = xb
    out[i, 3] = vb


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_sure_rest_shortcut_changes_no_result(precision):
    dtype, vec3 = (np.float32, wp.vec3f) if precision == "float32" else (np.float64, wp.vec3d)
    rng = np.random.default_rng(11)
    count, eps, eps_v = 20000, 1e-5, 1e-3
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dt = 10.0 ** rng.uniform(-7, -1, count)
    # the normal push |a|, the restitution e and the normal speed each log-spread around the shortcut's bounds
    # (|a| dt ~ eps_v / 2, e W ~ eps_v / 2, e W dt ~ eps / 2); a third with e = 0
    push = 0.5 * eps_v / dt * 10.0 ** rng.uniform(-3, 1, count)
    e = np.where(rng.uniform(size=count) < 1 / 3, 0.0, rng.uniform(0.0, 1.0, count))
    speed = np.minimum(0.5 * eps_v, 0.5 * eps / dt) * 10.0 ** rng.uniform(-3, 1, count) / np.maximum(e, 1e-3)
    vn = -speed * np.where(rng.uniform(size=count) < 0.8, 1.0, -1.0)  # (a fifth heading out)
    d = eps * rng.uniform(-2.0, 2.0, count)  # in the band, behind the plane and beyond the band
    d0 = np.where(rng.uniform(size=count) < 0.2, -2.0 * eps, d - vn * dt)  # (a fifth behind since before the step)
    tangent = rng.normal(size=(count, 3))
    tangent -= np.sum(tangent * n, 1)[:, None] * n
    x = d[:, None] * n + tangent * 0.1
    v = vn[:, None] * n + tangent * rng.uniform(0, 1e-2, (count, 1))
    x0 = d0[:, None] * n + tangent * 0.1
    v0 = v - 0.5 * rng.normal(size=(count, 3)) * dt[:, None]
    pushed_in = rng.uniform(size=count) < 0.9
    a0 = -push[:, None] * n * np.where(pushed_in, 1.0, -1.0)[:, None] + tangent * push[:, None]
    mu = np.where(rng.uniform(size=count) < 0.5, 0.0, 0.5)
    arrays = [a.astype(dtype) for a in (x, v, x0, v0, a0, n, e, mu, dt)]
    inputs = [wp.array(a, dtype=vec3 if a.ndim == 2 else wp.dtype_from_numpy(dtype), device="cpu") for a in arrays]
    out = wp.zeros((count, 4), dtype=vec3, device="cpu")
    s = wp.dtype_from_numpy(dtype)
    wp.launch(both_responses, dim=count, inputs=[*inputs, s(eps), s(eps_v)], outputs=[out], device="cpu")
    got = out.numpy()
    np.testing.assert_array_equal(got[:, 0], got[:, 2])
    np.testing.assert_array_equal(got[:, 1], got[:, 3])
    # the states cover the shortcut on both sides: pushed in and heading in within its bounds and beyond them
    w2 = vn * vn + 2.0 * push * np.maximum(d, 0.0)
    within = pushed_in & (vn < 0) & (push * dt <= 0.5 * eps_v) & (e * e * w2 <= 0.25 * eps_v ** 2) & \
        (e * e * w2 * dt * dt <= 0.25 * eps ** 2)
    assert count // 10 < np.count_nonzero(within) < count - count // 10
