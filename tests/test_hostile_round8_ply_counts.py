"""A PLY header with a negative element count (``element face -1``). In a binary file the count went to
``np.frombuffer(..., count=-1)``, which reads *every* byte left: a face count of -1 loaded whatever
faces the rest of the file held, in silence, and ``element vertex -1`` was NumPy's "buffer size must
be a multiple of element size"; an ASCII file's was "cannot reshape array". Now a count below 0 is
refused by name, before the body is read."""

import struct

import pytest

import particledyn as pd


def header(fmt, vertices, faces):
    return (f"ply\nformat {fmt} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n").encode()


BINARY = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2)
ASCII = b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"


@pytest.mark.parametrize("fmt,body", [("binary_little_endian", BINARY), ("ascii", ASCII)], ids=["binary", "ascii"])
@pytest.mark.parametrize("vertices,faces,element", [(3, -1, "face"), (-1, 1, "vertex"), (-3, 1, "vertex")])
def test_a_negative_element_count_is_refused_by_name(tmp_path, fmt, body, vertices, faces, element):
    path = tmp_path / "mesh.ply"
    path.write_bytes(header(fmt, vertices, faces) + body)
    with pytest.raises(pd.SceneError, match=rf"mesh\.ply: element {element} has count -\d+ \(a count is 0 or more\)"):
        pd.load_mesh(path)


@pytest.mark.parametrize("fmt,body", [("binary_little_endian", BINARY), ("ascii", ASCII)], ids=["binary", "ascii"])
def test_the_counts_of_the_file_read(tmp_path, fmt, body):
    path = tmp_path / "mesh.ply"
    path.write_bytes(header(fmt, 3, 1) + body)
    assert pd.load_mesh(path)[1].tolist() == [[0, 1, 2]]
