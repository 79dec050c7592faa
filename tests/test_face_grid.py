"""The mesh collider's face grid (particledyn.shapes.face_grid, kernels/shapes.py closest_face).

Oracles: Warp's own BVH query (``wp.mesh_query_point_no_sign``) for the closest face within a reach,
on points near and far from a mesh of uneven triangles, with a cell per bucket and hashed; a NumPy
enumeration of which faces each cell must list (every face within the band of a point of the cell);
the mesh collider's fast path against its reference path, bit for bit on the CPU.
"""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn import shapes
from particledyn.kernels import shapes as kernels
from particledyn.scenes.drape import mesh_path


def ellipsoid():
    """An outward-wound ellipsoid: the shipped ball mesh (an icosphere of 320 triangles) stretched, so its
    triangles are of uneven size and shape."""
    v, f = pd.load_mesh(mesh_path("ball.obj"))
    v = v / np.linalg.norm(v - v.mean(axis=0), axis=1).max()
    return v * np.array([0.5, 0.3, 0.8]) + np.array([0.1, -0.2, 0.05]), f


def make_grid(v, f, band):
    tri = v.astype(np.float32)[f]
    lower, cell, dims, buckets, start, faces = shapes.face_grid(tri, band)
    mesh = wp.Mesh(points=wp.array(v, dtype=wp.vec3f, device="cpu"),
                   indices=wp.array(f.reshape(-1), dtype=wp.int32, device="cpu"), bvh_constructor="sah")
    g = kernels.FaceGrid()
    g.mesh = mesh.id
    g.tri = wp.array(np.concatenate([tri.min(1, keepdims=True), tri.max(1, keepdims=True), tri], 1).reshape(-1, 3),
                     dtype=wp.vec3f, device="cpu")
    g.start = wp.array(start, dtype=wp.int32, device="cpu")
    g.faces = wp.array(faces, dtype=wp.int32, device="cpu")
    g.corners = wp.array(shapes.listed_corners(tri, faces), dtype=wp.vec3f, device="cpu")
    g.lower = wp.vec3f(*lower)
    g.inv_cell = wp.float32(1.0 / cell)
    g.dims = wp.vec3i(*dims)
    g.buckets = wp.int32(buckets)
    g.bucket_mult, g.bucket_shift = (wp.uint32(k) for k in shapes.bucket_hash(buckets, int(np.prod(dims))))
    g.band = wp.float32(band)
    return g, mesh, (lower, cell, dims, buckets, start, faces)


@wp.kernel
def both_queries(g: kernels.FaceGrid, x: wp.array(dtype=wp.vec3f), reach: float, out: wp.array(dtype=wp.vec4f)):
    i = wp.tid()
    found, face, u, v = kernels.closest_face(g, x[i], reach)
    q = wp.mesh_query_point_no_sign(g.mesh, x[i], reach)
    d_grid = float(-1.0)
    d_bvh = float(-1.0)
    if found:
        d_grid = wp.length(wp.mesh_eval_position(g.mesh, face, u, v) - x[i])
    if q.result:
        d_bvh = wp.length(wp.mesh_eval_position(g.mesh, q.face, q.u, q.v) - x[i])
    out[i] = wp.vec4f(d_grid, d_bvh, float(face), float(q.face))


def points_near(v, n, rng):
    """Points scattered about the surface (within ~5 % of its size), and some anywhere around it."""
    c = v.mean(axis=0)
    pick = v[rng.integers(0, len(v), n)]
    near = c + (pick - c) * (1.0 + rng.uniform(-0.08, 0.08, (n, 1))) + rng.normal(0.0, 0.01, (n, 3))
    far = rng.uniform(-1.5, 1.5, (n // 4, 3))
    nan = np.full((1, 3), np.nan)
    return np.concatenate([near, far, nan]).astype(np.float32)


@pytest.mark.parametrize("hashed", [False, True])
def test_grid_finds_the_bvh_closest_face_within_reach(monkeypatch, hashed):
    v, f = ellipsoid()
    if hashed:  # a budget below the cells' count: cells share hashed buckets
        monkeypatch.setattr(shapes, "_GRID_PAIRS_MIN", 0)
        monkeypatch.setattr(shapes, "_GRID_CELLS_PER_PAIR", 0.1)
        monkeypatch.setattr(shapes, "_GRID_BUCKETS_PER_CELL", 0.25)
    band = shapes.face_grid_band(v.astype(np.float32)[f])
    g, mesh, (_, _, dims, buckets, _, _) = make_grid(v, f, band)
    assert (buckets < int(np.prod(dims))) == hashed
    x = points_near(v, 4000, np.random.default_rng(1))
    xs = wp.array(x, dtype=wp.vec3f, device="cpu")
    out = wp.zeros(len(x), dtype=wp.vec4f, device="cpu")
    for reach in (1e-5, 1e-3, 0.5 * band, band):
        wp.launch(both_queries, dim=len(x), inputs=[g, xs, reach, out], device="cpu")
        o = out.numpy()
        assert np.isnan(x[-1]).all() and o[-1, 0] == -1.0  # a NaN position: no face (and no stray read)
        np.testing.assert_array_equal(o[:-1, 0] >= 0, o[:-1, 1] >= 0)  # found where the BVH finds one
        both = (o[:, 0] >= 0) & (o[:, 1] >= 0)
        assert both.sum() > (50 if reach > 1e-4 else 0)
        # the same distance (the same face but for ties at shared edges and corners)
        np.testing.assert_allclose(o[both, 0], o[both, 1], rtol=0, atol=2e-7)
        unique = both & (o[:, 2] == o[:, 3])
        np.testing.assert_array_equal(o[unique, 0], o[unique, 1])


def test_every_cell_lists_every_face_within_the_band():
    v, f = ellipsoid()
    tri = v.astype(np.float32)[f]
    band = shapes.face_grid_band(tri)
    lower, cell, dims, buckets, start, faces = shapes.face_grid(tri, band)
    rng = np.random.default_rng(2)
    # NumPy: the distance from each point to each face, over a dense sampling of the face (an upper bound)
    samples = np.einsum("sk,fkd->fsd", rng.dirichlet((1, 1, 1), 100), tri.astype(np.float64))  # [F, S, 3]
    x = points_near(v, 160, rng)[:-1].astype(np.float64)
    dist = np.concatenate([np.linalg.norm(samples[None] - part[:, None, None], axis=-1).min(axis=2)
                           for part in np.array_split(x, 8)])  # [P, F]
    c = np.floor((x.astype(np.float32) - lower) * np.float32(1.0 / cell)).astype(np.int64)
    inside = ((c >= 0) & (c < np.array(dims))).all(axis=1)
    near = np.flatnonzero(dist.min(axis=1) < 0.9 * band)
    assert len(near) > 20
    for p in near:
        assert inside[p]
        number = (c[p, 2] * dims[1] + c[p, 1]) * dims[0] + c[p, 0]
        if buckets == np.prod(dims):  # one bucket a cell, else Knuth's multiplicative hash into 2^k buckets
            b = number
        else:
            assert buckets & (buckets - 1) == 0
            b = (number * 2654435761 % 2**32) >> (32 - (buckets.bit_length() - 1))
        listed = set(faces[start[b]:start[b + 1]].tolist())
        assert set(np.flatnonzero(dist[p] < 0.9 * band).tolist()) <= listed


def test_mesh_collider_fast_path_equals_reference_path():
    v, f = ellipsoid()

    def build():
        b = pd.Builder()
        rng = np.random.default_rng(3)
        top = v[np.argsort(v[:, 1])[-40:]]
        b.add_particles(top + np.array([0.0, 0.02, 0.0]) + rng.normal(0, 0.003, top.shape),
                        rng.normal(0, 0.5, top.shape) + np.array([0.0, -2.0, 0.0]), 0.01)
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_mesh_collider(v, f, restitution=0.3, friction=0.4)
        return b.build(device="cpu", precision="float32")

    fast, ref = build(), build()
    solver = pd.SymplecticEuler()
    fast.run(solver, 1e-3, 60)
    for _ in range(60):
        solver.step(ref, 1e-3)
    free_fall = -2.0 - 9.81 * 0.06
    assert np.mean(np.abs(fast.velocities()[:, 1] - free_fall) > 0.5) > 0.5  # most met the mesh
    np.testing.assert_array_equal(fast.positions(), ref.positions())
    np.testing.assert_array_equal(fast.velocities(), ref.velocities())
