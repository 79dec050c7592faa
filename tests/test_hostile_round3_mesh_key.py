"""A scene file's mesh ``file = ""`` (a cloth's ``[[meshes]]`` or a ``[[colliders]]`` mesh): the empty name was
joined to the scene file's folder, so the error named that folder (``mesh file '.' is a folder``), not the key.
Now it names the key."""

import pytest

import particledyn as pd
from particledyn.scenefile import load_scene


@pytest.mark.parametrize("table,where", [
    ('[[meshes]]\nfile = ""\n', r"\[\[meshes\]\]\[0\].file must name a mesh file, got ''"),
    ('[[particles]]\nposition = [0, 1, 0]\n[[colliders]]\ntype = "mesh"\nfile = " "\n',
     r"\[\[colliders\]\]\[0\].file must name a mesh file, got ' '"),
])
def test_an_empty_mesh_file_name_is_named_by_its_key(tmp_path, table, where):
    (tmp_path / "s.toml").write_text(table)
    with pytest.raises(pd.SceneError, match=rf"^s.toml: {where}$"):
        load_scene(tmp_path / "s.toml")
