"""``add_cloth_mesh(..., weld=tol)`` (and a scene file's ``[[meshes]] weld``) with a face index out of range:
the welding renumbered the faces through NumPy indexing before any check, so -1 wrapped round to the last
vertex (a face (0, 2, -1) built as (0, 2, 3), in silence) and an index past the end was NumPy's IndexError.
Now the indices are checked first, with the message the mesh gets without ``weld``."""

import numpy as np
import pytest

import particledyn as pd

SQUARE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize("faces,named", [([[0, 1, 2], [0, 2, -1]], r"face 1 \(0, 2, -1\) refers to a vertex out of range"),
                                         ([[0, 1, 5]], r"face 0 \(0, 1, 5\) refers to a vertex out of range")])
def test_an_index_out_of_range_is_named_with_or_without_weld(faces, named):
    for weld in (None, 0.01):
        with pytest.raises(pd.SceneError, match=named):
            pd.Builder().add_cloth_mesh(SQUARE, faces, weld=weld)


def test_a_scene_files_mesh_with_weld_names_the_index(tmp_path):
    (tmp_path / "square.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 -1\n")
    (tmp_path / "s.toml").write_text('[[meshes]]\nfile = "square.ply"\nweld = 0.001\n')
    from particledyn.scenefile import load_scene
    with pytest.raises(pd.SceneError, match=r"s.toml: \[\[meshes\]\]\[0\].*face 1 \(0, 2, -1\) refers to a vertex "
                                            r"out of range"):
        load_scene(tmp_path / "s.toml").builder(seed=0)


def test_welding_still_merges_the_sewn_vertices():
    panels = np.concatenate([SQUARE, SQUARE[[1, 2]] + [0.0, 0.0, 1e-6], [[2.0, 0.0, 0.0], [2.0, 1.0, 0.0]]])
    faces = [[0, 1, 2], [0, 2, 3], [4, 6, 7], [4, 7, 5]]  # the second panel's left side sewn to the first's right
    b = pd.Builder()
    idx = b.add_cloth_mesh(panels, faces, weld=1e-3)
    # (one index per given vertex: the sewn ones share their particles, tests/test_hostile_round9b_weld_indices.py)
    assert idx.tolist() == [0, 1, 2, 3, 1, 2, 4, 5]
    assert b.particle_count == 6 and b.build().triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]
