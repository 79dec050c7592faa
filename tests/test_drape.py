"""The shape scenes: the drape (a cloth over a sphere on a table) and the napkin (a cloth mesh from a
shipped file onto a mesh collider) build, run on the fast path, and keep every particle outside every
shape (NumPy signed distances)."""

import numpy as np

import particledyn as pd
from particledyn.scenes import choose, get_scene
from particledyn.scenes.drape import mesh_path


def test_drape_keeps_the_cloth_on_the_sphere_and_table_and_repeats_bit_for_bit():
    scene = get_scene("drape")
    runs = []
    for _ in range(2):
        system = scene.builder(size=8).build()
        choice = choose(scene, system)
        system.run(choice.solver, choice.dt, round(0.5 / choice.dt))
        runs.append(system.positions())
    x = runs[0]
    np.testing.assert_array_equal(runs[0], runs[1])
    to_sphere = np.linalg.norm(x - np.array([-0.25, 0.6, 0.0]), axis=1) - 0.2
    q = np.abs(x - np.array([0.0, 0.2, 0.0])) - np.array([0.6, 0.2, 0.5])
    to_box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    thickness = 0.005
    assert to_sphere.min() > thickness - 1e-5 and to_box.min() > thickness - 1e-5
    assert (to_sphere < thickness + 1e-3).any() and (to_box < thickness + 1e-3).any()  # it lies on both


def test_napkin_is_a_cloth_from_the_shipped_mesh_file_resting_on_the_ball():
    vertices, faces = pd.load_mesh(mesh_path("napkin.obj"))
    assert vertices.shape == (217, 3) and faces.shape == (384, 3)
    scene = get_scene("napkin")
    system = scene.builder().build()
    assert system.particle_count == 217
    choice = choose(scene, system)
    system.run(choice.solver, choice.dt, round(0.6 / choice.dt))
    x = system.positions()
    ball_v, _ = pd.load_mesh(mesh_path("ball.obj"))
    # the icosphere's faces lie within r (1 - cos(half its edge angle)) of the sphere r = 0.35 about (0, 0.35, 0)
    r = np.linalg.norm(x - np.array([0.0, 0.35, 0.0]), axis=1)
    assert 0.35 * 0.97 < r.min() < 0.35 + 0.01  # on the ball, not in it
    assert np.isfinite(x).all() and x[:, 1].min() >= 0.0
