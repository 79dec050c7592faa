"""A closed mesh collider's grid-only queries (kernels/shapes.py closed_mesh_sdf, grid_ray; particledyn.shapes
closed_mesh, pseudo_normals).

Oracles: Warp's own queries on the same mesh (the winding number's sign, ``wp.mesh_query_point_sign_winding_number``;
the BVH's ray cast, ``wp.mesh_query_ray``); a box's closed-form signed distance; which meshes are closed, by
hand; the reference path (the same functions, launched apart) bit for bit on the CPU.
"""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn import shapes
from particledyn.kernels import shapes as kernels
from particledyn.scenes.drape import mesh_path
from test_face_grid import ellipsoid, make_grid, points_near
from test_shapes import box_mesh, sd_box


def test_closed_meshes_are_told_from_open_and_misoriented_ones():
    _, f = box_mesh((0, 0, 0), (1, 1, 1))
    assert shapes.closed_mesh(f)
    assert not shapes.closed_mesh(f[2:])  # two faces off: open
    flipped = f.copy()
    flipped[0] = flipped[0][::-1]
    assert not shapes.closed_mesh(flipped)  # one face wound the other way
    assert not shapes.closed_mesh(np.concatenate([f, f[:1]]))  # a face twice: an edge shared by three
    assert shapes.closed_mesh(pd.load_mesh(mesh_path("ball.obj"))[1])
    assert pd.Builder().add_mesh_collider(*box_mesh((0, 0, 0), (1, 1, 1))).closed
    assert not pd.Builder().add_mesh_collider(box_mesh((0, 0, 0), (1, 1, 1))[0], f[2:]).closed


def closed_grid(v, f):
    g, mesh, _ = make_grid(v, f, shapes.face_grid_band(v.astype(np.float32)[f]))
    winding = wp.Mesh(points=wp.array(v, dtype=wp.vec3f, device="cpu"),
                      indices=wp.array(f.reshape(-1), dtype=wp.int32, device="cpu"), support_winding_number=True)
    g.mesh = winding.id
    g.normals = wp.array(shapes.pseudo_normals(v.astype(np.float32)[f], f), dtype=wp.vec3f, device="cpu")
    return g, (mesh, winding)


@wp.kernel
def signed_both_ways(g: kernels.FaceGrid, x: wp.array(dtype=wp.vec3f), reach: float, out: wp.array(dtype=wp.vec3f)):
    i = wp.tid()
    d, n = kernels.closed_mesh_sdf(wp.vec3f(), float(0.0), g, x[i], reach)
    s = wp.mesh_query_point_sign_winding_number(g.mesh, x[i], 1.0e3, 2.0, 0.5)
    out[i] = wp.vec3f(d, s.sign, wp.length(n))


@pytest.mark.parametrize("mesh", ["ellipsoid", "box"])
def test_pseudo_normal_sign_is_the_winding_numbers(mesh):
    # points about the surface (many whose closest point is on an edge or a corner: the box's), and the reach's
    # clamp: nothing within min(reach, band) reads as that distance, a lower bound
    rng = np.random.default_rng(5)
    if mesh == "box":
        v, f = box_mesh((0.1, 0.0, -0.05), (0.4, 0.3, 0.5))
        v = v.astype(np.float32).astype(np.float64)
        x = (v[rng.integers(0, 8, 3000)] * rng.uniform(0.9, 1.1, (3000, 1))
             + rng.normal(0, 0.02, (3000, 3))).astype(np.float32)
    else:
        v, f = ellipsoid()
        x = points_near(v, 3000, rng)[:-1]
    g, keep = closed_grid(v, f)
    out = wp.zeros(len(x), dtype=wp.vec3f, device="cpu")
    band = float(g.band)
    for reach in (1e-3, 0.5 * band, 10.0):
        wp.launch(signed_both_ways, dim=len(x), inputs=[g, wp.array(x, dtype=wp.vec3f, device="cpu"), reach, out],
                  device="cpu")
        d, sign, norm = out.numpy().T
        q = np.float32(min(reach, band))
        near = d != q  # found within q (else d reads q exactly)
        assert near.sum() > 50 and (np.abs(d[near]) < q).all()
        np.testing.assert_array_equal(np.sign(d[near]), sign[near])  # inside where the winding number says
        np.testing.assert_allclose(norm[near], 1.0, rtol=1e-5)
        if mesh == "box":
            exact = sd_box(x.astype(np.float64), np.array([0.1, 0.0, -0.05]), np.array([0.4, 0.3, 0.5]))
            np.testing.assert_allclose(d[near], exact[near], rtol=0, atol=2e-6)
            assert (np.abs(exact[~near]) >= q * (1.0 - 1e-5)).all()  # nothing nearer than the clamp


@wp.kernel
def rays_both_ways(g: kernels.FaceGrid, mesh: wp.uint64, x: wp.array(dtype=wp.vec3f), u: wp.array(dtype=wp.vec3f),
                   length: wp.array(dtype=float), out: wp.array(dtype=wp.vec4f)):
    i = wp.tid()
    hit, s, n = kernels.grid_ray(g, x[i], u[i], length[i])
    q = wp.mesh_query_ray(mesh, x[i], u[i], length[i])
    a = float(-1.0)
    b = float(-1.0)
    if hit:
        a = s
    if q.result:
        b = q.t
    out[i] = wp.vec4f(a, b, wp.dot(wp.normalize(n), wp.normalize(q.normal)), 0.0)


def test_grid_ray_meets_the_faces_the_bvh_ray_meets():
    # segments from near and far, short and long (past the grid), against Warp's BVH ray cast
    v, f = ellipsoid()
    g, (mesh, _) = closed_grid(v, f)
    rng = np.random.default_rng(7)
    x = np.concatenate([points_near(v, 2000, rng)[:-1], rng.normal(0, 3.0, (500, 3))]).astype(np.float32)
    aim = rng.normal(0, 0.3, x.shape) - x
    u = (aim / np.linalg.norm(aim, axis=1, keepdims=True)).astype(np.float32)
    length = np.exp(rng.uniform(np.log(1e-3), np.log(1e6), len(x))).astype(np.float32)
    out = wp.zeros(len(x), dtype=wp.vec4f, device="cpu")
    arrays = [wp.array(a, dtype=t, device="cpu") for a, t in ((x, wp.vec3f), (u, wp.vec3f), (length, float))]
    wp.launch(rays_both_ways, dim=len(x), inputs=[g, mesh.id, *arrays, out], device="cpu")
    grid_s, bvh_s, cos, _ = out.numpy().T
    hits = bvh_s >= 0
    assert hits.sum() > 300 and (~hits).sum() > 300
    np.testing.assert_array_equal(grid_s >= 0, hits)
    np.testing.assert_allclose(grid_s[hits], bvh_s[hits], rtol=1e-4, atol=1e-5)
    assert (np.abs(cos[hits]) > 0.999).all()  # the same face (or its neighbour across an edge, nearly flat)


def test_closed_mesh_collider_fast_path_equals_reference_path_and_holds_particles_out():
    # particles dropped fast and slow onto the closed box mesh: the reference path (its kernels launched apart)
    # gives the fast path's bits, and none ends inside the box
    v, f = box_mesh((0.0, 0.0, 0.0), (0.4, 0.3, 0.5))

    def build():
        b = pd.Builder()
        rng = np.random.default_rng(9)
        x = rng.uniform(-0.6, 0.6, (60, 3)) + np.array([0.0, 1.0, 0.0])
        vel = rng.normal(0, 1.0, (60, 3)) - np.array([0.0, 1.0, 0.0]) * np.geomspace(1.0, 1e4, 60)[:, None]
        b.add_particles(x, vel, 0.01)
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        assert b.add_mesh_collider(v, f, restitution=0.4, friction=0.3).closed
        return b.build(device="cpu", precision="float32")

    fast, ref = build(), build()
    solver = pd.SymplecticEuler()
    fast.run(solver, 1e-3, 80)
    for _ in range(80):
        solver.step(ref, 1e-3)
    np.testing.assert_array_equal(fast.positions(), ref.positions())
    np.testing.assert_array_equal(fast.velocities(), ref.velocities())
    assert (sd_box(fast.positions().astype(np.float64), np.zeros(3), np.array([0.4, 0.3, 0.5])) > -1e-5).all()
