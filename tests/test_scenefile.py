"""Scene files naming mesh files and shape colliders: the same scene as the builder calls, and errors
that name the file and the table."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.meshes import save_obj
from particledyn.scenefile import load_scene


def quad_grid(n, h):
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    idx = rows * n + cols
    pos = np.stack([cols.reshape(-1) * h, np.zeros(n * n), rows.reshape(-1) * h], 1)
    return pos, np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)


SCENE = """
[scene]
solver = "symplectic-euler"
dt = 1e-3
steps = 5

[[meshes]]
name = "cloth"
file = "meshes/cloth.obj"
origin = [-0.2, 1.0, -0.2]
density = 0.5
stiffness = 50.0
damping = 0.01
bend_stiffness = 5.0

[[forces]]
type = "gravity"

[[colliders]]
type = "sphere"
center = [0, 0, 0]
radius = 0.5
friction = 0.3
thickness = 0.01

[[colliders]]
type = "box"
center = [0, -1, 0]
half_extents = [2, 0.5, 2]
velocity = [0.1, 0, 0]

[[colliders]]
type = "capsule"
a = [-1, 0, 0]
b = [-1, 0, 1]
radius = 0.1

[[colliders]]
type = "mesh"
file = "meshes/cloth.obj"
origin = [3, 0, 0]
restitution = 0.0
"""


def test_a_scene_file_names_a_mesh_file_and_colliders(tmp_path):
    (tmp_path / "meshes").mkdir()
    pos, quads = quad_grid(5, 0.1)
    save_obj(tmp_path / "meshes" / "cloth.obj", pos, quads)
    (tmp_path / "drop.toml").write_text(SCENE)
    b = load_scene(tmp_path / "drop.toml").builder()
    ref = pd.Builder()
    ref.add_cloth_mesh(pos + np.array([-0.2, 1.0, -0.2]), quads, density=0.5, stiffness=50.0, damping=0.01,
                       bend_stiffness=5.0)
    assert b.particle_count == ref.particle_count and b.spring_count == ref.spring_count
    np.testing.assert_array_equal(np.concatenate(b._pos), np.concatenate(ref._pos))
    kinds = [c.kind for c in b._colliders]
    assert kinds == ["sphere", "box", "capsule", "mesh"]
    sphere, box = b._colliders[:2]
    assert sphere.friction == 0.3 and sphere.thickness == 0.01 and tuple(box.velocity) == (0.1, 0, 0)
    system = b.build()
    system.run(pd.SymplecticEuler(), 1e-3, 5)
    assert np.isfinite(system.positions()).all()


@pytest.mark.parametrize("table,message", [
    ('[[colliders]]\ntype = "sphere"\ncenter = [0, 0, 0]\nradius = -1.0\n', r"\[\[colliders\]\]\[0\]\.radius"),
    ('[[colliders]]\ntype = "cone"\n', r"\[\[colliders\]\]\[0\]\.type"),
    ('[[colliders]]\ntype = "box"\ncenter = [0, 0, 0]\nhalf_extents = [1, 1, 1]\nsize = 2\n', "size"),
    ('[[colliders]]\ntype = "mesh"\nfile = "none.obj"\n', "does not exist"),
])
def test_bad_collider_tables_name_the_table(tmp_path, table, message):
    text = '[[particles]]\npositions = [[0, 1, 0]]\n\n' + table
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(pd.SceneError, match=message):
        load_scene(tmp_path / "bad.toml")


def test_a_bad_mesh_file_is_named_with_its_table(tmp_path):
    (tmp_path / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    (tmp_path / "m.toml").write_text('[[meshes]]\nfile = "broken.obj"\n')
    with pytest.raises(pd.SceneError, match=r"m.toml: \[\[meshes\]\]\[0\]: cloth mesh: face 0 .* zero area"):
        load_scene(tmp_path / "m.toml")
