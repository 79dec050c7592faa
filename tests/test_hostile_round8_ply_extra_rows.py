"""An ASCII PLY whose body holds more than its header counts: a face (or vertex) added to the body
without raising ``element face N``. The reader stopped at the header's counts and the rest was
dropped, in silence: a mesh with a face missing. Now values after the last element are refused,
naming how many (trailing white space and line ends are no values)."""

import pytest

import particledyn as pd

HEADER = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
          "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
BODY = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n"


def test_a_face_beyond_the_header_count_is_refused(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text(HEADER + BODY + "3 0 2 3\n")
    with pytest.raises(pd.SceneError, match=r"mesh\.ply: 4 values after the last element .*header"):
        pd.load_mesh(path)


def test_trailing_white_space_is_no_value(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text(HEADER + BODY + "\n\n   \r\n")
    assert pd.load_mesh(path)[1].tolist() == [[0, 1, 2]]
