"""Shape colliders in recordings: read back from the .rrd and checked against the scene's shapes
and, for moving shapes, against the closed form of their motion (center + velocity t or
center + offset(t), rotated by |w| t about w)."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.loop import simulate
from particledyn.recorder.drawing import axis_angle_quaternions, quaternion_multiply, z_to
from particledyn.scenes import get_scene

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from particledyn.recorder import Recorder  # noqa: E402


def _components(path):
    """{entity: {component: (static rows, {frame: row})}} of everything under /world/colliders."""
    out = {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if not chunk.entity_path.startswith("/world/colliders"):
            continue
        rb = chunk.to_record_batch()
        frames = None if chunk.is_static else rb.column("frame").to_pylist()
        for name in rb.schema.names:
            if ":" not in name:
                continue
            static, temporal = out.setdefault(chunk.entity_path, {}).setdefault(name, ([], {}))
            for k, row in enumerate(rb.column(name)):
                if not row.is_valid:
                    continue
                if frames is None:
                    static.append(np.array(row.as_py()))
                else:
                    temporal[frames[k]] = np.array(row.as_py())
    return out


def _record(tmp_path, system, steps, every, dt, solver="symplectic-euler", name="run"):
    path = tmp_path / f"{name}.rrd"
    times = []
    with Recorder(path, body="cloth", overwrite=True, energy=False) as rec:
        rec.open(system)
        times.append(system.time)
        for _ in range(steps // every):
            system.run(pd.make_solver(solver), dt, every)
            rec.log()
            times.append(system.time)
    return path, times


def test_drape_draws_its_sphere_and_table_once(tmp_path):
    system = get_scene("drape").builder(4, 0).build()
    path, _ = _record(tmp_path, system, steps=6, every=2, dt=4e-4)
    c = _components(path)
    assert set(c) == {"/world/colliders/box_0", "/world/colliders/sphere_0", "/world/colliders/plane_0"}
    box, sphere = c["/world/colliders/box_0"], c["/world/colliders/sphere_0"]
    np.testing.assert_allclose(box["Boxes3D:half_sizes"][0][0], [[0.6, 0.2, 0.5]], rtol=1e-6)
    np.testing.assert_allclose(box["Transform3D:translation"][0][0].reshape(3), [0.0, 0.2, 0.0], atol=1e-7)
    np.testing.assert_allclose(sphere["Ellipsoids3D:half_sizes"][0][0], [[0.2, 0.2, 0.2]], rtol=1e-6)
    np.testing.assert_allclose(sphere["Transform3D:translation"][0][0].reshape(3), [-0.25, 0.6, 0.0], atol=1e-7)
    for entity in c.values():  # static shapes: nothing logged per frame
        assert all(not temporal for _, temporal in entity.values())


def test_napkin_draws_its_ball_mesh_once(tmp_path):
    sc = get_scene("napkin")
    system = sc.builder(1, 0).build()
    path, _ = _record(tmp_path, system, steps=4, every=2, dt=5e-4)
    c = _components(path)
    assert set(c) == {"/world/colliders/mesh_0", "/world/colliders/plane_0"}
    mesh = c["/world/colliders/mesh_0"]
    (verts,), temporal = mesh["Mesh3D:vertex_positions"]
    (faces,), _ = mesh["Mesh3D:triangle_indices"]
    assert not temporal
    collider = next(s for s in system.colliders if getattr(s, "kind", "") == "mesh")
    np.testing.assert_allclose(verts, collider.vertices, atol=1e-6)
    np.testing.assert_array_equal(faces, collider.faces)
    assert len(faces) == 320


@wp.func
def _bob(t: float):
    # offset (0, 0.1 sin 2t, 0), velocity (0, 0.2 cos 2t, 0)
    return wp.vec3(0.0, 0.1 * wp.sin(2.0 * t), 0.0), wp.vec3(0.0, 0.2 * wp.cos(2.0 * t), 0.0)


def test_moving_shapes_are_drawn_where_their_motion_puts_them(tmp_path):
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 3.0, 0.0], [1.0, 3.0, 0.5]]))
    b.add_force(pd.Gravity())
    sv, sw = np.array([0.5, 0.0, -0.25]), np.array([0.0, 0.0, 0.0])
    b.add_sphere((0.0, 0.5, 0.0), 0.3, velocity=sv)
    bw = np.array([0.3, 1.0, -0.2])
    b.add_box((1.0, 0.2, 0.0), (0.3, 0.2, 0.1), velocity=(0.0, 0.0, 0.4), angular_velocity=bw)
    b.add_capsule((-1.0, 0.2, 0.0), (-0.6, 0.4, 0.1), 0.1, motion=_bob)
    b.add_capsule((2.0, 0.2, 0.0), (2.0, 0.2, 0.6), 0.05)  # static, along +z
    system = b.build()
    path, times = _record(tmp_path, system, steps=9, every=3, dt=1e-2, name="moving")
    c = _components(path)
    assert set(c) == {f"/world/colliders/{e}" for e in ("sphere_0", "box_0", "capsule_0", "capsule_1")}

    def poses(entity):
        static, temporal = c[entity]["Transform3D:translation"]
        assert not static, "a moving shape's pose must not be static (it would hide the frames')"
        q = c[entity]["Transform3D:quaternion"][1]
        assert sorted(temporal) == list(range(len(times)))
        return (np.array([temporal[f].reshape(3) for f in sorted(temporal)]),
                np.array([q[f].reshape(4) for f in sorted(q)]))

    t = np.array(times)
    assert t[-1] == pytest.approx(0.09)
    centers, quats = poses("/world/colliders/sphere_0")
    np.testing.assert_allclose(centers, np.array([0.0, 0.5, 0.0]) + t[:, None] * sv, atol=1e-12)
    np.testing.assert_allclose(quats, np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)), atol=1e-12)

    centers, quats = poses("/world/colliders/box_0")
    np.testing.assert_allclose(centers, np.array([1.0, 0.2, 0.0]) + t[:, None] * np.array([0.0, 0.0, 0.4]),
                               atol=1e-12)
    k, speed = bw / np.linalg.norm(bw), np.linalg.norm(bw)
    expect = np.stack([np.concatenate([k * np.sin(0.5 * speed * ti), [np.cos(0.5 * speed * ti)]]) for ti in t])
    np.testing.assert_allclose(quats, expect, atol=1e-7)
    # the drawn rotation turns a box corner as the shapes' Rodrigues rotation does
    corner = np.array([0.3, 0.2, 0.1])
    for ti, q in zip(t, quats):
        th = speed * ti
        rod = corner * np.cos(th) + np.cross(k, corner) * np.sin(th) + k * (k @ corner) * (1 - np.cos(th))
        qv, qw = q[:3], q[3]
        turned = corner + 2 * qw * np.cross(qv, corner) + 2 * np.cross(qv, np.cross(qv, corner))
        np.testing.assert_allclose(turned, rod, atol=1e-6)

    centers, _ = poses("/world/colliders/capsule_0")
    expect = np.array([-0.8, 0.3, 0.05]) + np.stack([np.zeros_like(t), 0.1 * np.sin(2 * t), np.zeros_like(t)], 1)
    np.testing.assert_allclose(centers, expect, atol=1e-6)  # the motion function, evaluated in float32

    static = c["/world/colliders/capsule_1"]
    np.testing.assert_allclose(static["Transform3D:translation"][0][0].reshape(3), [2.0, 0.2, 0.3], atol=1e-7)
    assert not static["Transform3D:translation"][1]
    np.testing.assert_allclose(static["Capsules3D:lengths"][0][0], [0.6], rtol=1e-6)
    np.testing.assert_allclose(static["Capsules3D:radii"][0][0], [0.05], rtol=1e-6)
    np.testing.assert_allclose(static["Capsules3D:translations"][0][0], [[0.0, 0.0, -0.3]], atol=1e-7)
    # capsule_0: Rerun's +z axis turned onto the segment: the ends at center -/+ half segment
    drawn = c["/world/colliders/capsule_0"]
    (length,), (start,), (turn,) = (drawn[n][0][0] for n in
                                    ("Capsules3D:lengths", "Capsules3D:translations", "Capsules3D:quaternions"))
    half = np.array([0.2, 0.1, 0.05])
    qv, qw = turn[:3], turn[3]
    z = np.array([0.0, 0.0, 1.0]) * length
    end = start + z + 2 * qw * np.cross(qv, z) + 2 * np.cross(qv, np.cross(qv, z))
    np.testing.assert_allclose(start, -half, atol=1e-7)
    np.testing.assert_allclose(end, half, atol=1e-6)


def test_no_shapes_no_shape_entities(tmp_path):
    system = get_scene("cloth-drop").builder(3, 0).build()
    path, _ = _record(tmp_path, system, steps=2, every=1, dt=5e-4, solver="verlet")
    c = _components(path)
    assert all("/plane_" in e for e in c)


def test_quaternion_helpers_against_rotation_matrices():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(20, 3))
    d[0] = (0.0, 0.0, -2.0)
    d[1] = (0.0, 0.0, 3.0)
    q = z_to(d)
    for qi, di in zip(q, d):
        qv, qw = qi[:3], qi[3]
        z = np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(z + 2 * qw * np.cross(qv, z) + 2 * np.cross(qv, np.cross(qv, z)),
                                   di / np.linalg.norm(di), atol=1e-12)
    w = rng.normal(size=(5, 3))
    a, b = axis_angle_quaternions(w, 0.7), axis_angle_quaternions(w, 0.4)
    np.testing.assert_allclose(quaternion_multiply(a, b), axis_angle_quaternions(w, 1.1), atol=1e-12)
