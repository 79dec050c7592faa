"""``pd.load_mesh`` and ``load_scene`` given what is not a file name: ``5`` or ``None`` were TypeErrors from
``os.fspath``, bytes a mesh of "unknown format b'.obj'", and ``load_scene("")`` read the current folder
("cannot read the scene file ([Errno 21] Is a directory: '.')"). Each is now a SceneError naming the argument,
as ``pd.Recorder``'s path is checked."""

import pytest

import particledyn as pd
from particledyn.scenefile import load_scene


@pytest.mark.parametrize("value,says", [(5, "must be a file name"), (None, "must be a file name"),
                                        (b"cloth.obj", "must be a file name"), ("", "is empty")])
def test_load_mesh_refuses_what_is_not_a_file_name(value, says):
    with pytest.raises(pd.SceneError, match=rf"^load_mesh: path {says}"):
        pd.load_mesh(value)


@pytest.mark.parametrize("value,says", [(5, "must be a file name"), (None, "must be a file name"),
                                        (b"s.toml", "must be a file name"), ("", "is empty")])
def test_load_scene_refuses_what_is_not_a_file_name(value, says):
    with pytest.raises(pd.SceneError, match=rf"^load_scene: path {says}"):
        load_scene(value)


def test_file_names_still_load(tmp_path):
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    vertices, faces = pd.load_mesh(tmp_path / "tri.obj")
    assert vertices.shape == (3, 3) and faces.tolist() == [[0, 1, 2]]
    (tmp_path / "s.toml").write_text("[[particles]]\nposition = [0, 0, 0]\n")
    assert load_scene(str(tmp_path / "s.toml")).builder(seed=0).particle_count == 1
