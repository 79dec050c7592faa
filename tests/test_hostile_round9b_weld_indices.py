"""``add_cloth_mesh(vertices, faces, weld=tol)`` returned the welded mesh's particles (V' of them),
where its docstring and docs/meshes.md promise the particle of each given vertex, shape [V]: past the
first merged vertex ``idx[k]`` was another vertex's particle (nailing a sewn seam's vertices by their
file indices nailed the far edge, in silence) and ``idx[k]`` for k >= V' an IndexError. A scene file's
``[[nails]] of = "cloth"`` took block index k as particle first + k likewise, and refused the file's
last vertices as outside the block. Now each given vertex maps to its particle (merged ones share it),
in the builder and in scene files; without weld nothing changes."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenefile import load_scene

# two unit squares side by side in y = 0, the second's left edge (vertices 4, 5) a copy of the first's right
PANELS = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1],
                   [1, 0, 1e-7], [1, 0, 1 + 1e-7], [2, 0, 0], [2, 0, 1]], dtype=float)
FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 6, 7], [4, 7, 5]])


def test_each_given_vertex_maps_to_its_particle():
    b = pd.Builder()
    idx = b.add_cloth_mesh(PANELS, FACES, weld=1e-3)
    assert idx.shape == (len(PANELS),) and b.particle_count == 6
    s = b.build(precision="float64")
    # every given vertex's particle sits where the vertex is (to the weld's tolerance)
    np.testing.assert_allclose(s.positions()[idx], PANELS, atol=1e-6)
    assert idx[4] == idx[1] and idx[5] == idx[2]  # the seam: one particle each


def test_nailing_a_seam_by_its_file_indices_nails_the_seam():
    b = pd.Builder()
    idx = b.add_cloth_mesh(PANELS, FACES, weld=1e-3)
    b.nail(idx[[4, 5, 6, 7]])
    s = b.build(precision="float64")
    np.testing.assert_allclose(np.sort(s.positions()[s.nailed][:, 0]), [1, 1, 2, 2], atol=1e-6)


def test_without_weld_the_indices_are_the_particles_in_order():
    b = pd.Builder()
    b.add_particle((5, 5, 5))
    idx = pd.Builder().add_cloth_mesh(PANELS[:4], FACES[:2])
    assert idx.tolist() == [0, 1, 2, 3]
    assert b.add_cloth_mesh(PANELS[:4], FACES[:2]).tolist() == [1, 2, 3, 4]


def test_a_scene_files_nails_of_a_welded_mesh_name_the_files_vertices(tmp_path):
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in PANELS] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in FACES]
    (tmp_path / "panels.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "s.toml").write_text(
        '[scene]\ndt = 1e-3\nsteps = 1\n\n[[particles]]\nposition = [9, 9, 9]\n\n'
        '[[meshes]]\nname = "cloth"\nfile = "panels.obj"\nweld = 0.001\n\n'
        '[[nails]]\nof = "cloth"\ni = [6, 7]\n')
    s = load_scene(tmp_path / "s.toml").builder(seed=0).build(precision="float64")
    np.testing.assert_allclose(s.positions()[s.nailed], PANELS[[6, 7]], atol=1e-6)
    (tmp_path / "s.toml").write_text(
        '[scene]\ndt = 1e-3\nsteps = 1\n\n[[meshes]]\nname = "cloth"\nfile = "panels.obj"\nweld = 0.001\n\n'
        '[[nails]]\nof = "cloth"\ni = [8]\n')
    with pytest.raises(pd.SceneError, match=r"index 8 is outside block 'cloth' of 8 vertices"):
        load_scene(tmp_path / "s.toml").builder(seed=0)
