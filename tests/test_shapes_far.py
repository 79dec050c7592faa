"""The shapes' far tests (kernels/shapes.py sphere_far, box_far, capsule_far): the cheap first test of a still
shape's contact and response, which skips a particle that is surely beyond a reach of the surface.

Oracle: each shape's closed-form signed distance in NumPy (float64): a point the test calls far is no nearer than
the reach (less float32's rounding), and a point farther than the reach (plus that rounding) is called far.
"""

import numpy as np
import pytest
import warp as wp

from particledyn.kernels import shapes as kernels

SIZE = {"sphere": (0.7, 0.7, 0.7), "box": (0.3, 0.5, 0.2), "capsule": (0.0, 0.0, 0.4)}
RADIUS = {"sphere": 0.7, "box": 0.05, "capsule": 0.25}


def signed_distance(kind: str, p: np.ndarray) -> np.ndarray:
    """The shape's signed distance at points p [N, 3] (float64): sphere |p| - r; box of half extents s rounded by r;
    capsule: the segment -s .. s grown by r."""
    s, r = np.array(SIZE[kind]), RADIUS[kind]
    if kind == "sphere":
        return np.linalg.norm(p, axis=1) - r
    if kind == "box":
        q = np.abs(p) - s
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - r
    h = np.clip(p @ s / (s @ s), -1.0, 1.0)
    return np.linalg.norm(p - h[:, None] * s, axis=1) - r


@wp.kernel
def far_tests(size: wp.vec3f, radius: float, p: wp.array(dtype=wp.vec3f), reach: wp.array(dtype=float),
              out: wp.array(dtype=wp.int32, ndim=2)):
    i = wp.tid()
    out[i, 0] = wp.where(kernels.sphere_far(size, radius, p[i], reach[i]), 1, 0)
    out[i, 1] = wp.where(kernels.box_far(size, radius, p[i], reach[i]), 1, 0)
    out[i, 2] = wp.where(kernels.capsule_far(size, radius, p[i], reach[i]), 1, 0)


@pytest.mark.parametrize("kind", ["sphere", "box", "capsule"])
def test_far_means_beyond_the_reach_of_the_surface(kind):
    rng = np.random.default_rng(11)
    n = 20000
    p = rng.uniform(-1.2, 1.2, (n, 3)).astype(np.float32)
    reach = rng.choice([1e-5, 1e-3, 0.05, 0.3], n).astype(np.float32)
    out = wp.zeros((n, 3), dtype=wp.int32, device="cpu")
    wp.launch(far_tests, dim=n, inputs=[wp.vec3f(*SIZE[kind]), RADIUS[kind], wp.array(p, dtype=wp.vec3f, device="cpu"),
                                        wp.array(reach, dtype=float, device="cpu")], outputs=[out], device="cpu")
    far = out.numpy()[:, ["sphere", "box", "capsule"].index(kind)] == 1
    d = signed_distance(kind, p.astype(np.float64))
    rounding = 1e-6  # (float32's rounding of |p|^2 and of the bound's square, at |p| ~ 1)
    assert np.all(d[far] >= reach[far] - rounding)
    assert np.all(far[d >= reach + rounding])
    assert 0.05 < far.mean() < 0.99  # (both answers are exercised)
    assert not far[d < 0.0].any()  # (inside: never far)
