"""Numbers in mesh files that Python reads but no OBJ or PLY writer writes: ``1_0`` (float() and int()
take it as 10) and, in OBJ text, another script's digits (``３`` as 3). ``v 1_0 0 0`` put a vertex at
x = 10 m, ``f 1 2 1_0`` took vertex 10, a PLY body's ``1_0`` was 10.0 and a PLY header's ``element face
0_1`` a count of 1, all in silence. Now each is refused, naming the line or the token (and a PLY property
given twice, whose ASCII table read the first column, in silence); plain numbers
(signs, exponents, OBJ's ``i/t/n`` corners) read as before."""

import numpy as np
import pytest

import particledyn as pd

PLY = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       "element face 1\nproperty list uchar int vertex_indices\nend_header\n")


@pytest.mark.parametrize("text,match", [
    ("v 0 0 0\nv 1_0 0 0\nv 0 1 0\nf 1 2 3\n", r"m.obj:2: bad vertex 'v 1_0 0 0'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3_0\n", r"m.obj:4: bad face 'f 1 2 3_0'"),
    ("v 0 0 0\nv １ 0 0\nv 0 1 0\nf 1 2 3\n", r"m.obj:2: bad vertex"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 ３\n", r"m.obj:4: bad face"),
])
def test_obj_numbers_python_reads_but_obj_has_not_are_refused(tmp_path, text, match):
    (tmp_path / "m.obj").write_text(text, encoding="utf-8")
    with pytest.raises(pd.SceneError, match=match):
        pd.load_mesh(tmp_path / "m.obj")


@pytest.mark.parametrize("text,match", [
    (PLY + "0 0 0\n1_0 0 0\n0 1 0\n3 0 1 2\n", r"'1_0' is not a number"),
    (PLY + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2_0\n", r"'2_0' is not an integer"),
    (PLY.replace("element face 1", "element face 0_1") + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
     r"element face has count '0_1'"),
])
def test_ply_numbers_with_an_underscore_are_refused(tmp_path, text, match):
    (tmp_path / "m.ply").write_text(text)
    with pytest.raises(pd.SceneError, match=match):
        pd.load_mesh(tmp_path / "m.ply")


def test_plain_numbers_still_read(tmp_path):
    (tmp_path / "m.obj").write_text("v -0 +0 0\nv 1e0 0 0 # ｘ\nv 0 1.0E-0 .0\nf 1//1 2/3 -1/4/5\n", encoding="utf-8")
    v, f = pd.load_mesh(tmp_path / "m.obj")
    np.testing.assert_array_equal(v, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert f.tolist() == [[0, 1, 2]]
    (tmp_path / "m.ply").write_text(PLY + "0 0 0\n1e0 0 0\n0 +1 0\n3 0 1 2\n")
    v, f = pd.load_mesh(tmp_path / "m.ply")
    np.testing.assert_array_equal(v, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert f.tolist() == [[0, 1, 2]]


@pytest.mark.parametrize("binary", [False, True])
def test_a_ply_property_given_twice_is_refused(tmp_path, binary):
    # (an ASCII vertex table read the first x, in silence; a binary one was NumPy's "field 'x' occurs more than once")
    head = PLY.replace("property float x\n", "property float x\nproperty float x\n")
    if binary:
        import struct

        head = head.replace("format ascii 1.0", "format binary_little_endian 1.0")
        body = struct.pack("<12f", 0, 5, 0, 0, 1, 6, 0, 0, 0, 7, 1, 0) + struct.pack("<Biii", 3, 0, 1, 2)
        (tmp_path / "m.ply").write_bytes(head.encode() + body)
    else:
        (tmp_path / "m.ply").write_text(head + "0 5 0 0\n1 6 0 0\n0 7 1 0\n3 0 1 2\n")
    with pytest.raises(pd.SceneError, match=r"m.ply: element vertex has property 'x' twice"):
        pd.load_mesh(tmp_path / "m.ply")
