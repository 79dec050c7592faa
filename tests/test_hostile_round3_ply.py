"""ASCII PLY faces with more than one list property, and list properties in other elements. The faces
were the face element's *last* list: MeshLab's ``property list uchar float texcoord`` after
``vertex_indices`` was "malformed PLY (invalid literal for int() ... b'0.5')", and an integer list after
it (``flags``) replaced the faces, in silence, where its values were in range. Lists of another element
(an ``edge`` element's ``vertex_pair``) were skipped as one token each, and what followed was misread
("face 0 has 0 corners"). Now the faces are the ``vertex_indices`` (or ``vertex_index``) list, every other
list is skipped by its own count, and a vertex list property (which the vertex table cannot hold) is
refused by name, as binary files refuse lists they cannot read."""

import pytest

import particledyn as pd

VERTICES = ("element vertex 4\nproperty float x\nproperty float y\nproperty float z\n", "0 0 0\n1 0 0\n1 1 0\n0 1 0\n")


def write(tmp_path, elements: str, body: str):
    path = tmp_path / "mesh.ply"
    path.write_text(f"ply\nformat ascii 1.0\n{VERTICES[0]}{elements}end_header\n{VERTICES[1]}{body}")
    return path


@pytest.mark.parametrize("props,rows", [
    # MeshLab's wedge texture coordinates after the indices
    ("property list uchar int vertex_indices\nproperty list uchar float texcoord\n",
     "3 0 1 2 6 0 0 1 0 1 1\n3 0 2 3 6 0 0 1 1 0 1\n"),
    # an integer list after the indices, its values in range (it replaced the faces)
    ("property list uchar int vertex_indices\nproperty list uchar int flags\n", "3 0 1 2 3 3 2 1\n3 0 2 3 3 1 2 3\n"),
    # another list first, and a scalar property between
    ("property list uchar int flags\nproperty uchar red\nproperty list uchar int vertex_index\n",
     "1 7 255 3 0 1 2\n2 8 9 0 3 0 2 3\n"),
])
def test_the_faces_are_the_vertex_indices_list(tmp_path, props, rows):
    vertices, faces = pd.load_mesh(write(tmp_path, f"element face 2\n{props}", rows))
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_a_list_in_another_element_is_skipped_by_its_count(tmp_path):
    elements = ("element edge 2\nproperty list uchar int vertex_pair\nproperty uchar red\n"
                "element face 2\nproperty list uchar int vertex_indices\n")
    _, faces = pd.load_mesh(write(tmp_path, elements, "2 0 1 9\n3 1 2 3 9\n3 0 1 2\n3 0 2 3\n"))
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_a_face_element_of_several_lists_none_of_them_indices_is_refused(tmp_path):
    props = "property list uchar int a\nproperty list uchar int b\n"
    with pytest.raises(pd.SceneError, match=r"mesh.ply: the face element has no vertex_indices list"):
        pd.load_mesh(write(tmp_path, f"element face 1\n{props}", "3 0 1 2 3 0 1 2\n"))


def test_a_vertex_list_property_is_refused_by_name(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                    "property list uchar float extra\nelement face 1\nproperty list uchar int vertex_indices\n"
                    "end_header\n0 0 0 1 5\n1 0 0 1 5\n0 1 0 1 5\n3 0 1 2\n")
    with pytest.raises(pd.SceneError, match=r"mesh.ply: the vertex element's list property 'extra' is not supported"):
        pd.load_mesh(path)
