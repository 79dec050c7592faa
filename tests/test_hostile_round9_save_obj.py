"""``particledyn.meshes.save_obj`` took its arguments unchecked: a float index was truncated (2.7 written
as vertex 3 of the file, i.e. index 2), -1 written as OBJ index 0 (a file naming no vertex), an index past
the last vertex and ``True`` (as 1) written as given, a NaN vertex written as ``nan``; ragged faces, a
1-D face list and 2-D vertices were NumPy's ValueError or IndexError, some after the file was opened.
Now each is a SceneError naming the argument, before the file is made; a valid mesh, polygons of five
corners too, reads back as written. Also held: ``validate.indices`` with a table shape and a count
names the index out of range (it indexed the table by a flat position: an IndexError or a wrong row)."""

import numpy as np
import pytest

import particledyn as pd
from particledyn import validate
from particledyn.meshes import save_obj

V = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 2.0, 0.0]]


@pytest.mark.parametrize("vertices,faces,says", [
    (V, [[0, 1, 2.7]], r"save_obj: faces must be integers, got 2\.7"),
    (V, [[0, 1, -1]], r"save_obj: faces: vertex -1 does not exist \(vertex_count = 5\)"),
    (V, [[0, 1, 2], [0, 1, 9]], r"save_obj: faces: vertex 9 does not exist"),
    (V, [[True, False, True]], r"save_obj: faces must be integers, got True"),
    (V, [[0, 1, 2], [0, 1]], r"save_obj: faces must be a non-empty table of shape \(F, k\), k >= 3"),
    (V, [0, 1, 2], r"save_obj: faces must be a non-empty table"),
    (V, [[0, 1]], r"save_obj: faces must be a non-empty table"),
    (V, np.zeros((0, 3), dtype=int), r"save_obj: faces must be a non-empty table"),
    ([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], [[0, 1, 2]], r"save_obj: vertices must be finite"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], r"save_obj: vertices must have shape \(n, 3\)"),
])
def test_a_bad_mesh_is_refused_before_the_file(tmp_path, vertices, faces, says):
    path = tmp_path / "out.obj"
    with pytest.raises(pd.SceneError, match=says):
        save_obj(path, vertices, faces)
    assert not path.exists()


@pytest.mark.parametrize("faces,read", [
    ([[0, 1, 2], [1, 3, 2]], [[0, 1, 2], [1, 3, 2]]),
    (np.array([[0, 1, 3, 2]], dtype=np.uint16), [[0, 1, 3, 2]]),
    ([[0, 1, 4, 3, 2]], [[0, 1, 4], [0, 4, 3], [0, 3, 2]]),  # (read back fanned into triangles)
])
def test_a_valid_mesh_reads_back_as_written(tmp_path, faces, read):
    path = tmp_path / "out.obj"
    save_obj(path, V, faces)
    v, f = pd.load_mesh(path)
    assert v.tolist() == V and f.tolist() == read


def test_indices_in_a_table_name_the_one_out_of_range():
    with pytest.raises(pd.SceneError, match=r"pairs: particle 7 does not exist \(particle_count = 4\)"):
        validate.indices([[0, 1], [2, 3], [1, 7]], "pairs", 4, shape=(-1, 2))
