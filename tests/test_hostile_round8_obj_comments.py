"""OBJ lines with a comment after the data (``f 1 2 3  # the lid``, ``v 0 0 0 # origin``). A ``#``
starts a comment anywhere on a line, as exporters and hand edits write it; the face's comment words
were read as corner indices and a valid file was refused as ``bad face 'f 1 2 3 # the lid'``. Now the
text from ``#`` on is no data (a vertex's comment happened to pass, being after its three numbers)."""

import pytest

import particledyn as pd


@pytest.mark.parametrize("text", [
    "v 0 0 0 # origin\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4 # the lid\n",
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4#no space\n",
    "# header\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 \\\n 3 4 # continued, then a comment\n",
])
def test_a_comment_after_the_data_is_no_data(tmp_path, text):
    path = tmp_path / "mesh.obj"
    path.write_text(text)
    vertices, faces = pd.load_mesh(path)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert faces.tolist() == [[0, 1, 2, 3]]


def test_a_bad_index_before_a_comment_is_still_refused(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 x # note\n")
    with pytest.raises(pd.SceneError, match=r"mesh\.obj:4: bad face"):
        pd.load_mesh(path)
