"""Binary PLY face elements with more than the one index list: a colour per face (``property uchar
red`` ...), a ``flags`` scalar, MeshLab's ``property list uchar float texcoord`` after the indices.
ASCII files read these (the faces are the ``vertex_indices`` list, the rest skipped), but a binary one
was refused as "binary PLY element 'face' with list properties is not supported": a valid file that
exporters write by default. Now the face element is read as one table whose row layout comes from the
first face (every list the same length in every row, as the reader needs already), the faces are its
``vertex_indices`` (or ``vertex_index``) list, and rows of another length are still refused by name."""

import struct

import pytest

import particledyn as pd

VERTS = ("element vertex 4\nproperty float x\nproperty float y\nproperty float z\n",
         struct.pack("<12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0))


def write(tmp_path, face_props: str, rows: bytes, order="<", fmt="binary_little_endian"):
    path = tmp_path / "mesh.ply"
    verts = VERTS[1] if order == "<" else struct.pack(">12f", *struct.unpack("<12f", VERTS[1]))
    path.write_bytes(f"ply\nformat {fmt} 1.0\n{VERTS[0]}element face 2\n{face_props}end_header\n".encode()
                     + verts + rows)
    return path


def test_scalar_properties_after_the_indices(tmp_path):
    props = ("property list uchar int vertex_indices\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\n")
    rows = struct.pack("<B3iBBB", 3, 0, 1, 2, 255, 0, 0) + struct.pack("<B3iBBB", 3, 0, 2, 3, 0, 255, 0)
    assert pd.load_mesh(write(tmp_path, props, rows)).__getitem__(1).tolist() == [[0, 1, 2], [0, 2, 3]]


def test_a_texcoord_list_and_a_scalar_before_the_indices_big_endian(tmp_path):
    props = "property int flags\nproperty list uchar int vertex_index\nproperty list uchar float texcoord\n"
    rows = (struct.pack(">iB3iB6f", 7, 3, 0, 1, 2, 6, 0, 0, 1, 0, 1, 1)
            + struct.pack(">iB3iB6f", 9, 3, 0, 2, 3, 6, 0, 0, 1, 1, 0, 1))
    vertices, faces = pd.load_mesh(write(tmp_path, props, rows, ">", "binary_big_endian"))
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_rows_of_another_length_are_still_refused(tmp_path):
    props = "property list uchar int vertex_indices\nproperty uchar red\n"
    rows = struct.pack("<B3iB", 3, 0, 1, 2, 1) + struct.pack("<B4iB", 4, 0, 1, 2, 3, 1)
    with pytest.raises(pd.SceneError, match="mixed sizes"):
        pd.load_mesh(write(tmp_path, props, rows))


def test_the_plain_index_list_still_reads(tmp_path):
    rows = struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B3i", 3, 0, 2, 3)
    faces = pd.load_mesh(write(tmp_path, "property list uchar int vertex_indices\n", rows))[1]
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]
