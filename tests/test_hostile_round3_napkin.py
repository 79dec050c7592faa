"""``particledyn run napkin --size 64`` (and ``sweep napkin --size 64``): the napkin's mesh file sets its resolution,
so the size was ignored, in silence (217 particles at any --size), as a scene file's would be if it were not refused.
Now a size other than its only one (1, the default) is refused in one line, as ``--size`` for a scene file is."""

import pytest

from particledyn import cli
from particledyn.errors import SceneError
from particledyn.scenes import get_scene
from hostile import one_error_line


@pytest.mark.parametrize("command", [["run", "napkin", "--steps", "1"],
                                     ["sweep", "napkin", "--worlds", "1", "--steps", "1"]])
def test_a_napkin_size_is_refused_in_one_line(tmp_path, capsys, command):
    assert cli.main([*command, "--size", "64", "--quiet"] + (["--out", str(tmp_path / "o")] if command[0] == "sweep"
                                                            else [])) == 2
    assert "napkin: the mesh file sets the resolution: size must be 1, got 64" in one_error_line(capsys)


def test_its_one_size_builds():
    scene = get_scene("napkin")
    assert scene.builder(1, 0).particle_count == scene.builder(None, 0).particle_count == 217
    with pytest.raises(SceneError, match="size must be 1, got 2"):
        scene.builder(2, 0)
