"""A scene file's table that is not a table (``scene = 5``, ``particles = [5]``, ``line = 5``): the
SceneError names its place once (it read ``[scene] [scene] must be a table``)."""

import re

import pytest

import particledyn as pd
from particledyn.scenefile import load_scene


@pytest.mark.parametrize("text,place", [("scene = 5\n", "[scene]"),
                                        ("particles = [5]\n", "[[particles]][0]"),
                                        ("[[particles]]\nline = 5\n", "[[particles]][0].line")])
def test_a_value_where_a_table_goes_is_named_once(tmp_path, text, place):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(pd.SceneError) as info:
        load_scene(str(path)).builder(None, 0)
    assert str(info.value) == f"s.toml: {place} must be a table"
    assert len(re.findall(re.escape(place.split(".")[0]), str(info.value))) == 1
