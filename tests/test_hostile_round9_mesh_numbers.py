"""Numbers in a mesh file as C reads them, not as Python does. ``float()`` and ``int()`` (and NumPy's
parse of bytes) take ``1_0`` as 10 and other scripts' digits (U+0663, ARABIC-INDIC DIGIT THREE) as 3:
an OBJ vertex ``v 1_0 0 0`` was loaded at x = 10, a face ``f 1 2 0_3`` used vertex 3, an ASCII PLY's
``1_0`` was 10 and a skipped PLY element's list count ``0_2`` was 2, in silence. Now such a
number is refused, naming the line or the row; plain numbers read as before."""

import numpy as np
import pytest

import particledyn as pd

VERTICES = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
ARABIC_THREE = "\u0663"


@pytest.mark.parametrize("text,says", [
    ("v 0 0 0\nv 1_0 0 0\nv 0 1 0\nf 1 2 3\n", r"mesh\.obj:2: bad vertex 'v 1_0 0 0' \(a number is ASCII digits"),
    (VERTICES + "f 1 2 0_3\n", r"mesh\.obj:5: bad face 'f 1 2 0_3'"),
    (VERTICES + f"f 1 2 {ARABIC_THREE}\n", r"mesh\.obj:5: bad face"),
    (f"v 0 0 0\nv {ARABIC_THREE} 0 0\nv 0 1 0\nf 1 2 3\n", r"mesh\.obj:2: bad vertex"),
])
def test_an_obj_number_python_alone_reads_is_refused(tmp_path, text, says):
    path = tmp_path / "mesh.obj"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(pd.SceneError, match=says):
        pd.load_mesh(path)


def test_plain_obj_numbers_and_a_non_ascii_name_read(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_text("o W\u00fcrfel\n" + VERTICES.replace("v 1 0 0", "v +1.0e0 0 0") + "f 1 2 3\nf -3 -1 -2\n",
                    encoding="utf-8")
    v, f = pd.load_mesh(path)
    assert v.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert f.tolist() == [[0, 1, 2], [1, 3, 2]]


HEADER = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
          "{extra}element face 1\nproperty list uchar int vertex_indices\nend_header\n")


@pytest.mark.parametrize("extra,body,says", [
    ("", "0 0 0\n1_0 0 0\n0 1 0\n3 0 1 2\n", r"mesh\.ply: vertex 1: property 'x': '1_0' is not a number"),
    ("element edge 1\nproperty list uchar int vertex_pair\n", "0 0 0\n1 0 0\n0 1 0\n0_2 0 1\n3 0 1 2\n",
     r"mesh\.ply: edge 0: the count of 'vertex_pair': '0_2' is not an integer"),
])
def test_a_ply_number_python_alone_reads_is_refused(tmp_path, extra, body, says):
    path = tmp_path / "mesh.ply"
    path.write_text(HEADER.format(extra=extra) + body)
    with pytest.raises(pd.SceneError, match=says):
        pd.load_mesh(path)


def test_a_skipped_ply_element_reads_as_before(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text(HEADER.format(extra="element edge 1\nproperty list uchar int vertex_pair\n")
                    + "0 0 0\n1.5 0 0\n0 1 0\n2 0 1\n3 0 1 2\n")
    v, f = pd.load_mesh(path)
    assert np.array_equal(v, [[0, 0, 0], [1.5, 0, 0], [0, 1, 0]]) and f.tolist() == [[0, 1, 2]]
