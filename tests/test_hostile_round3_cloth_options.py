"""A stiffness given for springs the same call leaves out: ``add_cloth_grid(shear=False, shear_stiffness=5)``
(``bend=False, bend_stiffness=5``; a scene file's grid likewise) built no shear (bend) springs and dropped the
stiffness in silence, and a scene file's ``chain = {..., bend_damping = 0.1}`` without ``bend_stiffness`` dropped
the damping; ``add_cloth_mesh(..., shear_stiffness=50)`` on a mesh without quads (no shear springs) dropped it too.
Each is now a SceneError naming the key, as ``rtol`` with a fixed-step solver is."""

import pytest

import particledyn as pd
from particledyn.scenefile import load_scene


@pytest.mark.parametrize("family", ["shear", "bend"])
def test_a_stiffness_for_springs_left_out_is_refused(family):
    with pytest.raises(pd.SceneError, match=rf"cloth grid {family}_stiffness applies to {family} springs, but "
                                            rf"{family} is False"):
        pd.Builder().add_cloth_grid(3, 3, 0.1, **{family: False, f"{family}_stiffness": 5.0})


@pytest.mark.parametrize("family", ["shear", "bend"])
def test_the_springs_asked_for_still_build(family):
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1, **{family: True, f"{family}_stiffness": 5.0})
    assert len(b.spring_families()[family]) == (8 if family == "shear" else 6)  # 2 x 2 cells x 2; 3 rows + 3 columns
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1, **{family: False})
    assert family not in b.spring_families()


@pytest.mark.parametrize("block,named", [
    ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nshear = false\nshear_stiffness = 5.0\n",
     r"s.toml: \[\[grids\]\]\[0\].*shear_stiffness applies to shear springs"),
    ("[[particles]]\nline = { start = [0, 0, 0], end = [1, 0, 0], count = 4 }\n"
     "chain = { stiffness = 10.0, bend_damping = 0.1 }\n",
     r"s.toml: \[\[particles\]\]\[0\].chain.bend_damping applies to the angle springs: give bend_stiffness"),
])
def test_scene_files_name_the_key(tmp_path, block, named):
    (tmp_path / "s.toml").write_text(block)
    with pytest.raises(pd.SceneError, match=named):
        load_scene(tmp_path / "s.toml").builder(seed=0)


def test_a_shear_stiffness_for_a_mesh_without_quads_is_refused():
    # a triangle mesh has no shear springs (they cross quads): the stiffness was dropped, in silence
    tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
    with pytest.raises(pd.SceneError, match=r"cloth mesh shear_stiffness applies to the shear springs across quads, "
                                            r"but the mesh has no quads"):
        pd.Builder().add_cloth_mesh(tri, [[0, 1, 2], [0, 2, 3]], shear_stiffness=50.0)
    b = pd.Builder()
    b.add_cloth_mesh(tri, [[0, 1, 2], [0, 2, 3]], shear_stiffness=0.0)  # (0 leaves out what there is not: fine)
    b.add_cloth_mesh(tri, [[0, 1, 2, 3]], shear_stiffness=50.0)  # a quad: its two diagonals at 50 N/m
    assert b.spring_count == 5 + 1 + 4 + 2  # triangles: 5 edges, 1 flip spring; the quad: 4 sides, 2 diagonals


def test_bending_given_where_there_is_nothing_to_bend_is_refused(tmp_path):
    # a chain of 2 particles has no inner particle for an angle spring, a lone triangle no interior edge for a flip
    # spring: the bend stiffness was dropped, in silence
    (tmp_path / "s.toml").write_text("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n"
                                     "chain = { stiffness = 10.0, bend_stiffness = 1.0 }\n")
    with pytest.raises(pd.SceneError, match=r"s.toml: \[\[particles\]\]\[0\].chain.bend_stiffness needs at least 3 "
                                            r"particles \(an angle spring at each inner one\), the block has 2"):
        load_scene(tmp_path / "s.toml")
    lone = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    with pytest.raises(pd.SceneError, match=r"cloth mesh bend_stiffness applies to the flip springs across interior "
                                            r"edges, but the mesh has none"):
        pd.Builder().add_cloth_mesh(lone, [[0, 1, 2]], bend_stiffness=2.0)
    pd.Builder().add_cloth_mesh(lone, [[0, 1, 2]])  # (the default, and 0, leave out what there is not)
    pd.Builder().add_cloth_mesh(lone, [[0, 1, 2]], bend_stiffness=0.0)
