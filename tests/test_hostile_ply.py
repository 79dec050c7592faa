"""A truncated ASCII PLY file: its last face's list is cut short, or faces the header counts are
missing. A SceneError naming the file and the face (the list used to be sliced to the corners
left: a quad read as a triangle, in silence)."""

import pytest

import particledyn as pd

HEADER = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
          "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
          "0 0 0\n1 0 0\n1 1 0\n0 1 0\n")


@pytest.mark.parametrize("faces,match", [
    ("3 0 1 2\n4 0 2 3", r"quad.ply: face 1 has 4 corners, but the file ends after 3 of them"),
    ("3 0 1 2\n255 0 2 3", r"quad.ply: face 1 has 255 corners, but the file ends after 3 of them"),
    ("3 0 1 2\n", r"quad.ply: the file ends before face 1 \(the header has 2 faces\)"),
])
def test_a_truncated_ascii_face_list_is_named(tmp_path, faces, match):
    path = tmp_path / "quad.ply"
    path.write_text(HEADER + faces)
    with pytest.raises(pd.SceneError, match=match):
        pd.load_mesh(path)


def test_the_whole_file_reads(tmp_path):
    path = tmp_path / "quad.ply"
    path.write_text(HEADER + "3 0 1 2\n4 0 1 2 3\n")
    vertices, faces = pd.load_mesh(path)
    assert vertices.shape == (4, 3)
    assert faces.tolist() == [[0, 1, 2], [0, 1, 2], [0, 2, 3]]  # the triangle, and the quad fanned
