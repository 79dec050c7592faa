"""OBJ lines continued with a backslash. The OBJ format lets a long line (a face of many corners, a
vertex) go on over the next line when it ends in ``\\``; such a file was refused as
``bad face 'f 1 2 \\'`` (or ``bad vertex``). Now a line ending in a backslash is joined with the next
one, and an error on the joined line still names the line it starts on."""

import pytest

import particledyn as pd


@pytest.mark.parametrize("text", [
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 \\\n 3 4\n",
    "v 0 0 0\nv 1 0 \\\n0\nv 1 1 0\nv 0 1 0\nf 1 \\\n2 \\\n3 \\\n4\n",
    "v 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nf 1 2\\\r\n 3 4\r\n",
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 \\  \n 3/3 4/4\n",
])
def test_a_line_continued_with_a_backslash_is_one_line(tmp_path, text):
    path = tmp_path / "mesh.obj"
    path.write_bytes(text.encode())
    vertices, faces = pd.load_mesh(path)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2, 3]]


def test_an_error_on_a_continued_line_names_the_line_it_starts_on(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 \\\n 0\n")
    with pytest.raises(pd.SceneError, match=r"mesh\.obj:4: face index 0 refers to no vertex"):
        pd.load_mesh(path)


def test_a_backslash_on_the_last_line_is_refused_by_name(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3 \\")
    with pytest.raises(pd.SceneError, match=r"mesh\.obj:4: .*backslash"):
        pd.load_mesh(path)
