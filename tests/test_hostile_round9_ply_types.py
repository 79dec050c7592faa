"""An ASCII PLY's values against the types its header declares. The reader took every vertex value as a
float64 and every face count and index through Python's ``int()``: a ``uchar red`` of 300, an ``int x`` of
0.5 and a ``float z`` of 1e39 were read in silence (a binary file cannot hold them), a ``short`` index of
65538 too, and ``int()`` read the index ``0_2`` as 2; a float literal as a count or an index was
"malformed PLY (invalid literal for int() ...)". Now each is refused by name (the element, its row and
property, the type declared), as a binary file's types bound its values; values the types hold read as
before (``+2`` is an integer, as C's ``strtol`` reads it). A binary file's float type for a list's count
or the corner indices is refused too (a float index 1.7 was read as vertex 1)."""

import struct

import numpy as np
import pytest

import particledyn as pd

VERTICES = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
FACES = [[0, 1, 2], [1, 3, 2]]


def ply(tmp_path, body, x="float", extra_vertex="", count="uchar", index="int", extra_face=""):
    path = tmp_path / "mesh.ply"
    path.write_text(f"ply\nformat ascii 1.0\nelement vertex 4\nproperty {x} x\nproperty float y\nproperty float z\n"
                    f"{extra_vertex}element face 2\nproperty list {count} {index} vertex_indices\n{extra_face}"
                    f"end_header\n{body}")
    return path


PLAIN = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n"


@pytest.mark.parametrize("options,body,says", [
    (dict(extra_vertex="property uchar red\n"), "0 0 0 300\n1 0 0 0\n0 1 0 0\n1 1 0 0\n3 0 1 2\n3 1 3 2\n",
     r"mesh\.ply: vertex 0: property 'red': 300 is beyond uint8's range \(0 \.\. 255\)"),
    (dict(extra_vertex="property char t\n"), "0 0 0 1\n1 0 0 -129\n0 1 0 0\n1 1 0 0\n3 0 1 2\n3 1 3 2\n",
     r"vertex 1: property 't': -129 is beyond int8's range"),
    (dict(x="int"), "0.5 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n",
     r"vertex 0: property 'x': '0\.5' is not an integer \(the header declares int32\)"),
    (dict(x="uint"), "0 0 0\n1e3 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n", r"vertex 1: property 'x': '1e3' is not an integer"),
    (dict(), "0 0 0\n1 0 0\n0 1 1e39\n1 1 0\n3 0 1 2\n3 1 3 2\n", r"vertex 2: property 'z': 1e39 is beyond float32's range"),
    (dict(), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2.0\n3 1 3 2\n", r"face 0: corner 2: '2\.0' is not an integer"),
    (dict(), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3.0 1 3 2\n", r"face 1: the count of 'vertex_indices': '3\.0'"),
    (dict(), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 0_2\n3 1 3 2\n", r"face 0: corner 2: '0_2' is not an integer"),
    (dict(index="short"), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 65538\n3 1 3 2\n",
     r"face 0: corner 2: 65538 is beyond int16's range"),
    (dict(index="uint"), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 -1\n", r"face 1: corner 2: -1 is beyond uint32's"),
    (dict(extra_face="property uchar red\n"), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2 7\n3 1 3 2 256\n",
     r"face 1: property 'red': 256 is beyond uint8's range"),
    (dict(index="float"), PLAIN, r"face 0: corner 0: the header declares float32, where an integer type goes"),
])
def test_a_value_its_declared_type_cannot_hold_is_refused_by_name(tmp_path, options, body, says):
    with pytest.raises(pd.SceneError, match=says):
        pd.load_mesh(ply(tmp_path, body, **options))


@pytest.mark.parametrize("options,body", [
    (dict(), PLAIN),
    (dict(x="int", extra_vertex="property uchar red\n"), "0 0 0 255\n+1 0 0 0\n0 1 0 9\n1 1 0 0\n3 0 1 +2\n3 1 3 2\n"),
    (dict(count="ushort", index="uint", extra_face="property float q\n"), "0 0 0\n1 0 0\n0 1 0\n1 1 0\n"
                                                                         "3 0 1 2 0.5\n3 1 3 2 -1e3\n"),
    (dict(x="double"), "0 0 0\n1e300 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n"),
])
def test_values_the_types_hold_read_as_written(tmp_path, options, body):
    v, f = pd.load_mesh(ply(tmp_path, body, **options))
    want = np.array([[float(t) for t in row.split()[:3]] for row in body.splitlines()[:4]])
    assert v.tolist() == want.tolist()
    assert f.tolist() == FACES


# --- binary files: a float type where an integer goes ---------------------------------------------------------


BINARY_VERTICES = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)


def binary(tmp_path, count, index, faces, extra=""):
    path = tmp_path / "mesh.ply"
    path.write_bytes((f"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                      f"property float z\nelement face 1\nproperty list {count} {index} vertex_indices\n{extra}"
                      f"end_header\n").encode() + BINARY_VERTICES + faces)
    return path


@pytest.mark.parametrize("count,index,faces,says", [
    ("uchar", "float", struct.pack("<B3f", 3, 0, 1, 1.7), r"face element: 'vertex_indices': the header declares float32"),
    ("float", "int", struct.pack("<f3i", 3.0, 0, 1, 2), r"face element: the count of 'vertex_indices': the header "
                                                         r"declares float32, where an integer type goes"),
])
def test_a_binary_float_index_or_count_is_refused(tmp_path, count, index, faces, says):
    """(A float index 1.7 was read as vertex 1, in silence.)"""
    with pytest.raises(pd.SceneError, match=says):
        pd.load_mesh(binary(tmp_path, count, index, faces))


def test_a_binary_float_list_beside_the_indices_reads(tmp_path):
    faces = struct.pack("<B3iB6f", 3, 0, 1, 2, 6, 0, 0, 1, 0, 0, 1)
    v, f = pd.load_mesh(binary(tmp_path, "uchar", "int", faces, "property list uchar float texcoord\n"))
    assert f.tolist() == [[0, 1, 2]] and v.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
