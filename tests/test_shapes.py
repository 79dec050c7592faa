"""Shape colliders (sphere, box, capsule, mesh, user SDF) against closed forms and the reference path.

Oracles: a particle resting on a sphere's top; leaving a frictionless sphere at cos(theta) =
2/3 cos(theta0); apex heights e^2 h off a box; the Coulomb stopping distance v^2 / (2 mu g) on a box
face (monotone: never reversed); a moving box's friction carrying a particle at the box's velocity;
no particle inside any shape after a step at 1e3 .. 1e6 m/s (NumPy signed distances); the fast path
(system.run) against the Witkin loop (solver.step), bit for bit on the CPU.
"""

import math
import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd

G = 9.81


def scene(particles, shapes, *, velocities=None, precision="float64", device="cpu", gravity=True):
    b = pd.Builder()
    b.add_particles(np.asarray(particles, dtype=float), None if velocities is None else np.asarray(velocities, float),
                    0.5)
    if gravity:
        b.add_force(pd.Gravity((0.0, -G, 0.0)))
    for method, args, options in shapes:
        getattr(b, method)(*args, **options)
    return b.build(device=device, precision=precision)


def trajectory(system, dt, steps, every=1):
    solver = pd.SymplecticEuler()
    xs, vs = [], []
    for _ in range(steps // every):
        system.run(solver, dt, every)
        xs.append(system.positions())
        vs.append(system.velocities())
    return np.array(xs), np.array(vs)


# NumPy signed distances (the oracles of "inside")
def sd_sphere(x, c, r):
    return np.linalg.norm(x - c, axis=-1) - r


def sd_box(x, c, he):
    q = np.abs(x - c) - he
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def sd_capsule(x, a, b, r):
    ab = b - a
    h = np.clip(((x - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - a - h[..., None] * ab, axis=-1) - r


def box_mesh(center, he):
    """The 12 outward-wound triangles of a box (a closed mesh)."""
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])
    faces = np.array([[0, 3, 2], [0, 2, 1], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [3, 7, 6], [3, 6, 2],
                      [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5]])
    return np.asarray(center, float) + s * np.asarray(he, float), faces


# --- closed forms ------------------------------------------------------------------------------------


def test_particle_rests_on_the_top_of_a_sphere(precision):
    system = scene([(0.0, 1.0, 0.0)], [("add_sphere", ((0, 0, 0), 1.0), {"restitution": 0.0})], precision=precision)
    xs, vs = trajectory(system, 1e-3, 500, every=50)
    np.testing.assert_allclose(xs[:, 0], [[0.0, 1.0, 0.0]] * len(xs), atol=1e-6)
    np.testing.assert_allclose(vs[:, 0], 0.0, atol=1e-6)


def test_sliding_off_a_frictionless_sphere_at_cos_theta_two_thirds():
    # from rest at theta0 on a sphere of radius R, frictionless: v^2 = 2 g R (cos th0 - cos th); it leaves
    # when v^2 / R = g cos th, at cos th = c = 2/3 cos th0, with v^2 = g R c; in free fall afterwards its
    # horizontal velocity stays v cos th = sqrt(g R c) c
    R, th0 = 1.0, 0.1
    start = (R * math.sin(th0), R * math.cos(th0), 0.0)
    system = scene([start], [("add_sphere", ((0, 0, 0), R), {"restitution": 0.0})])
    xs, vs = trajectory(system, 2e-4, 12500, every=25)
    gap = np.linalg.norm(xs[:, 0], axis=1) - R
    assert gap.min() > -1e-9  # never inside
    c = 2.0 / 3.0 * math.cos(th0)
    assert gap[-1] > 0.1  # it left
    np.testing.assert_allclose(vs[-1, 0, 0], math.sqrt(G * R * c) * c, rtol=5e-3)


def test_ball_dropped_on_a_box_bounces_to_e_squared_h(precision):
    e, h = 0.6, 0.5
    top = 0.25
    system = scene([(0.0, top + h, 0.0)], [("add_box", ((0, 0, 0), (1.0, top, 1.0)), {"restitution": e})],
                   precision=precision)
    xs, _ = trajectory(system, 1e-4, 12000, every=5)
    y = xs[:, 0, 1] - top
    assert y.min() > -1e-6
    first = int(np.argmax(y < 1e-3))  # the first impact
    apex = y[first:first + 8000].max()
    assert abs(apex - e * e * h) < 0.01 * e * e * h


def test_friction_stops_a_particle_on_a_box_face_at_v2_over_2_mu_g(precision):
    mu, v0 = 0.4, 1.5
    system = scene([(-0.5, 0.25, 0.0)], [("add_box", ((0, 0, 0), (1.0, 0.25, 1.0)), {"friction": mu,
                                                                                     "restitution": 0.0})],
                   velocities=[(v0, 0.0, 0.0)], precision=precision)
    xs, vs = trajectory(system, 1e-3, 800)
    x = xs[:, 0, 0]
    assert (np.diff(x) >= 0.0).all()  # never turned back
    tol = 1e-5 if precision == "float64" else 1e-4
    np.testing.assert_allclose(x[-1] - (-0.5), v0 * v0 / (2 * mu * G), rtol=tol)
    np.testing.assert_allclose(xs[:, 0, 1], 0.25, atol=1e-6)
    assert np.abs(vs[-1, 0]).max() == 0.0


def test_a_moving_box_carries_a_resting_particle_at_its_velocity():
    # the box moves at V; friction accelerates the particle at mu g until it moves with it (t = V / (mu g))
    V, mu = np.array([0.8, 0.0, 0.3]), 0.5
    system = scene([(0.0, 0.25, 0.0)], [("add_box", ((0, 0, 0), (1.0, 0.25, 1.0)),
                                         {"friction": mu, "restitution": 0.0, "velocity": V})])
    xs, vs = trajectory(system, 1e-3, 600, every=100)
    np.testing.assert_allclose(vs[-1, 0], V, atol=1e-9)
    np.testing.assert_allclose(xs[:, 0, 1], 0.25, atol=1e-6)
    # it slid for V / (mu g): it lags the box's own travel by |V|^2 / (2 mu g)
    t = 0.6
    lag = V * t - xs[-1, 0] * np.array([1, 0, 1])
    np.testing.assert_allclose(np.linalg.norm(lag), V @ V / (2 * mu * G), rtol=2e-2)


def test_a_spinning_sphere_drags_a_particle_on_its_top():
    # a sphere spinning about z at w: the surface at its top moves at -w R along x; friction carries the particle
    w, R = 2.0, 1.0
    system = scene([(0.0, R, 0.0)], [("add_sphere", ((0, 0, 0), R), {"friction": 1.0, "restitution": 0.0,
                                                                     "angular_velocity": (0, 0, w)})])
    _, vs = trajectory(system, 1e-3, 40, every=40)
    assert vs[-1, 0, 0] < -0.5 * w * R * 0.1  # dragged the way the surface moves (it then slides off)


# --- no tunnelling ------------------------------------------------------------------------------------


SHAPES = {
    "sphere": (("add_sphere", ((0, 0, 0), 0.5), {}), lambda x: sd_sphere(x, np.zeros(3), 0.5)),
    "box": (("add_box", ((0, 0, 0), (0.4, 0.3, 0.5)), {}), lambda x: sd_box(x, np.zeros(3), np.array([0.4, 0.3, 0.5]))),
    "capsule": (("add_capsule", ((-0.3, -0.2, 0), (0.3, 0.2, 0), 0.3), {}),
                lambda x: sd_capsule(x, np.array([-0.3, -0.2, 0]), np.array([0.3, 0.2, 0]), 0.3)),
    "mesh": (("add_mesh_collider", box_mesh((0, 0, 0), (0.4, 0.3, 0.5)), {}),
             lambda x: sd_box(x, np.zeros(3), np.array([0.4, 0.3, 0.5]))),
}


def entry_plane(kind, x0, u):
    """NumPy: where the ray x0 + s u first meets the sphere (r 0.5) or box (0.4, 0.3, 0.5) about 0, and
    the outward normal there; NaN rows for a miss."""
    if kind == "sphere":
        b = np.einsum("ij,ij->i", x0, u)
        disc = b * b - (np.einsum("ij,ij->i", x0, x0) - 0.25)
        s = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
        hit = x0 + s[:, None] * u
        return hit, hit / 0.5
    he = np.array([0.4, 0.3, 0.5])
    with np.errstate(divide="ignore"):
        a, b = (-he - x0) / u, (he - x0) / u
    near = np.minimum(a, b)
    s = near.max(axis=1)
    s[s > np.maximum(a, b).min(axis=1)] = np.nan
    axis = near.argmax(axis=1)
    n = np.zeros_like(x0)
    n[np.arange(len(x0)), axis] = -np.sign(u[np.arange(len(x0)), axis])
    return x0 + s[:, None] * u, n


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_no_particle_passes_through_at_any_speed(kind):
    # particles from a shell at 3 m aimed through the shape (near its center) at 1e3 .. 1e6 m/s: after one
    # step (which would carry them far beyond it) none is inside, none gained speed, and (e = 1, no gravity)
    # each is where the mirror image in the surface's tangent plane at the entry point puts it
    add, sd = SHAPES[kind]
    rng = np.random.default_rng(3)
    d = rng.normal(size=(24, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    start = 3.0 * d
    aim = rng.uniform(-0.1, 0.1, size=(24, 3))
    u = aim - start
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    dt = 1.0 / 60.0
    for speed in (1e3, 1e4, 1e5, 1e6):
        system = scene(start, [(add[0], add[1], {"restitution": 1.0})], velocities=speed * u, gravity=False)
        system.run(pd.SymplecticEuler(), dt, 1)
        x, v = system.positions(), system.velocities()
        assert (sd(x) > -1e-5).all(), (kind, speed, sd(x).min())
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), speed, rtol=1e-6)
        if kind in ("sphere", "box", "mesh"):
            hit, n = entry_plane("box" if kind == "mesh" else kind, start, u)
            assert np.isfinite(hit).all()
            free_end = start + speed * dt * u
            mirror = free_end - 2.0 * np.einsum("ij,ij->i", free_end - hit, n)[:, None] * n
            step = speed * dt  # the mesh is queried in float32 (wp.Mesh)
            np.testing.assert_allclose(x, mirror, rtol=0, atol=(3e-7 if kind == "mesh" else 1e-10) * step)


def test_fast_particle_between_a_sphere_and_a_floor_stays_out_of_both():
    system = scene([(0.0, 2.0, 0.0)], [("add_sphere", ((0, 0.5, 0), 0.5), {"restitution": 0.9}),
                                       ("add_plane", ((0, 0, 0), (0, 1, 0)), {})], velocities=[(0.0, -1e5, 0.0)],
                   gravity=False)
    for _ in range(5):
        system.run(pd.SymplecticEuler(), 1e-2, 1)
        x = system.positions()
        assert sd_sphere(x, np.array([0, 0.5, 0]), 0.5).min() > -1e-5
        assert x[:, 1].min() >= 0.0


def test_mesh_need_not_be_watertight():
    # the box without its bottom faces: the winding number still tells inside from outside
    v, f = box_mesh((0, 0, 0), (0.5, 0.5, 0.5))
    system = scene([(0.0, 1.0, 0.0), (0.2, 0.8, 0.1)], [("add_mesh_collider", (v, f[2:]), {"restitution": 0.0})])
    xs, _ = trajectory(system, 1e-3, 400, every=100)
    np.testing.assert_allclose(xs[-1, :, 1], 0.5, atol=1e-5)


# --- user SDF --------------------------------------------------------------------------------------------


@wp.func
def ground_wave(x: typing.Any, t: typing.Any):
    # the floor y = 0.1 (distance y - 0.1, normal +y)
    return x[1] - type(x[1])(0.1), type(x)(type(x[1])(0.0), type(x[1])(1.0), type(x[1])(0.0))


def test_user_sdf_collider_holds_particles_like_a_plane(precision):
    system = scene([(0.0, 0.5, 0.0)], [("add_sdf_collider", (ground_wave,), {"restitution": 0.0, "friction": 0.3})],
                   velocities=[(1.0, 0.0, 0.0)], precision=precision)
    xs, vs = trajectory(system, 1e-3, 1200, every=100)
    assert xs[:, 0, 1].min() > 0.1 - 1e-6
    np.testing.assert_allclose(xs[-1, 0, 1], 0.1, atol=1e-6)
    assert np.abs(vs[-1, 0]).max() == 0.0  # friction stopped it


# --- the fast path is the reference path ----------------------------------------------------------------


def all_shapes(precision):
    v, f = box_mesh((3.0, 0.0, 0.0), (0.4, 0.2, 0.4))
    rng = np.random.default_rng(7)
    x = rng.uniform(-1.0, 4.0, size=(40, 3)) * np.array([1.0, 0.0, 0.3]) + np.array([0.0, 1.0, 0.0])
    vel = rng.normal(size=(40, 3)) * np.array([1.0, 3.0, 1.0])
    vel[:4] *= 1e4  # a few fast ones
    return scene(x, [("add_sphere", ((0, 0, 0), 0.5), {"friction": 0.3}),
                     ("add_box", ((1.5, -0.2, 0), (0.5, 0.3, 0.5)), {"friction": 0.5, "velocity": (0.3, 0, 0),
                                                                    "angular_velocity": (0, 0.5, 0)}),
                     ("add_capsule", ((-1, 0, -0.2), (-0.5, 0.1, 0.2), 0.2), {"thickness": 0.01}),
                     ("add_mesh_collider", (v, f), {"friction": 0.2}),
                     ("add_sdf_collider", (ground_wave,), {"restitution": 0.2, "friction": 0.1})],
                 velocities=vel, precision=precision)


@pytest.mark.parametrize("name,precision", [("symplectic-euler", "float32"), ("symplectic-euler", "float64"),
                                            ("verlet", "float64")])
def test_fast_path_equals_the_reference_path_for_every_collider(name, precision):
    fast, reference = all_shapes(precision), all_shapes(precision)
    solver = pd.make_solver(name)
    assert fast.stepper(solver, 1e-3).fused
    fast.run(solver, 1e-3, 200)
    step = pd.make_solver(name)
    for _ in range(200):
        step.step(reference, 1e-3)
    np.testing.assert_array_equal(fast.positions(), reference.positions())
    np.testing.assert_array_equal(fast.velocities(), reference.velocities())
    assert fast.positions()[:, 1].min() > 0.1 - 1e-5  # all on or above the SDF floor


# --- input checks ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("call,message", [
    (lambda b: b.add_sphere((0, 0, 0), -1.0), "sphere 0: radius"),
    (lambda b: b.add_sphere((0, float("nan"), 0), 1.0), "sphere 0: center"),
    (lambda b: b.add_sphere((0, 0, 0), 1.0, restitution=1.5), "sphere 0: restitution"),
    (lambda b: b.add_sphere((0, 0, 0), 1.0, friction=-0.1), "sphere 0: friction"),
    (lambda b: b.add_sphere((0, 0, 0), 1.0, thickness=-0.1), "sphere 0: thickness"),
    (lambda b: b.add_box((0, 0, 0), (1, 0, 1)), "box 0: half_extents"),
    (lambda b: b.add_box((0, 0, 0), (1, 1, 1), velocity=(0, float("inf"), 0)), "box 0: velocity"),
    (lambda b: b.add_capsule((0, 0, 0), (1, 0, 0), 0.0), "capsule 0: radius"),
    (lambda b: b.add_mesh_collider([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]), "out of range"),
    (lambda b: b.add_mesh_collider([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]), "zero area"),
    (lambda b: b.add_sdf_collider(lambda x, t: 0), "must be a @wp.func"),
])
def test_bad_shapes_are_refused_naming_the_item(call, message):
    with pytest.raises(pd.SceneError, match=message):
        call(pd.Builder())


def test_outline_describes_each_shape():
    b = pd.Builder()
    b.add_sphere((1, 2, 3), 0.5, velocity=(1, 0, 0))
    b.add_capsule((0, 0, 0), (2, 0, 0), 0.1, thickness=0.02)
    v, f = box_mesh((0, 0, 0), (1, 1, 1))
    b.add_mesh_collider(v, f)
    sphere, capsule, mesh = (c.outline()[0] for c in b._colliders)
    assert sphere.kind == "sphere" and sphere.radius == 0.5 and tuple(sphere.center) == (1, 2, 3)
    assert tuple(sphere.velocity) == (1, 0, 0)
    assert tuple(capsule.center) == (1, 0, 0) and tuple(capsule.size) == (1, 0, 0) and capsule.thickness == 0.02
    assert mesh.kind == "mesh" and mesh.faces.shape == (12, 3)


def test_static_shapes_in_a_batch_give_each_worlds_own_bits():
    # no contact across worlds: each world of the batch is the scene run alone with its varied gravity
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.1, origin=(-0.15, 0.6, -0.15), mass=0.01, stiffness=50.0, damping=0.01)
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    b.add_sphere((0, 0, 0), 0.5, friction=0.3, restitution=0.0)
    b.add_box((0, -0.3, 0), (1.0, 0.3, 1.0), friction=0.3)
    gravity = np.array([[0.0, -G, 0.0], [0.0, -5.0, 0.0], [0.5, -G, 0.0]])
    batch = pd.Batch(b, worlds=3, vary={"gravity": gravity})
    batch.run(pd.SymplecticEuler(), 1e-3, 300)
    for i in range(3):
        alone, _ = batch.world_builder(i)
        system = alone.build()
        system.run(pd.SymplecticEuler(), 1e-3, 300)
        np.testing.assert_array_equal(batch.positions(i), system.positions())
        assert np.linalg.norm(system.positions(), axis=1).min() > 0.5 - 1e-5
