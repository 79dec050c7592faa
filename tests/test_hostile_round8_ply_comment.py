"""A PLY header whose comment (or obj_info) holds the words ``end_header``. The header's end was found
as the first ``end_header`` bytes anywhere, so ``comment written by the end_header tool`` ended the
header in mid-comment: the elements after it were never read and a valid file was refused as
"a PLY mesh needs 'vertex' and 'face' elements" (binary files likewise). Now the header ends at the
first line that is ``end_header`` itself."""

import struct

import pytest

import particledyn as pd

ELEMENTS = ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\n")


@pytest.mark.parametrize("comment", ["comment written by the end_header tool\n", "obj_info end_header\n",
                                     "comment end_header\r\n"])
def test_end_header_in_a_comment_does_not_end_the_header(tmp_path, comment):
    path = tmp_path / "mesh.ply"
    path.write_bytes(f"ply\nformat ascii 1.0\n{comment}{ELEMENTS}end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n".encode())
    vertices, faces = pd.load_mesh(path)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2]]


def test_binary_end_header_in_a_comment(tmp_path):
    path = tmp_path / "mesh.ply"
    header = f"ply\nformat binary_little_endian 1.0\ncomment end_header\n{ELEMENTS}end_header\n".encode()
    path.write_bytes(header + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2))
    vertices, faces = pd.load_mesh(path)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2]]


def test_a_header_without_its_end_line_is_still_refused(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text(f"ply\nformat ascii 1.0\ncomment end_header\n{ELEMENTS}0 0 0\n")
    with pytest.raises(pd.SceneError, match="not a PLY file"):
        pd.load_mesh(path)
