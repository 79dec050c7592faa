"""Hostile round 7: a scene file whose value is valid in type but beyond what the run's precision
holds (a stiffness of 1e39 in float32, a particle too far from the origin for its springs, a mass
whose inverse overflows, a sphere's radius, gravity, a plane's point) is refused while the scene is
built in that precision, after the file was read: the error named the builder's item alone
(``spring 0 has stiffness 1e+39 ...``), not the file nor the table. It now names both, and the
table's own item (its particle or spring k), as the file's other errors do."""

import pytest

import particledyn as pd
from particledyn import cli
from particledyn.scenefile import load_scene

CASES = {
    "grid_stiffness": ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nstiffness = 1e39\n",
                       "[[grids]][0] (the table's spring 0): spring 0 has stiffness 1e+39, beyond float32's range"),
    "far": ("[[particles]]\npositions = [[0.0, 0.0, 0.0]]\n"
            "[[particles]]\npositions = [[1e4, 0.0, 0.0], [1e4, 0.1, 0.0]]\n"
            "[[springs]]\ni = [1]\nj = [2]\nstiffness = 10.0\n",
            "[[particles]][1] (the table's particle 0): particle 1 is 1e+04 m from the origin"),
    "inverse_mass": ("[[particles]]\npositions = [[0.0, 0.0, 0.0]]\n"
                     "[[particles]]\npositions = [[1.0, 0.0, 0.0]]\nmass = 1e-300\n",
                     "[[particles]][1] (the table's particle 0): particle 1 has inverse mass"),
    "spring_table": ("[[particles]]\npositions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]\n"
                     "[[springs]]\ni = [0]\nj = [1]\nstiffness = 10.0\n"
                     "[[springs]]\ni = [0, 1]\nj = [1, 2]\nstiffness = [10.0, 1e39]\n",
                     "[[springs]][1] (the table's spring 1): spring 2 has stiffness 1e+39"),
    "sphere": ("[[particles]]\npositions = [[0.0, 0.0, 0.0]]\n"
               "[[colliders]]\ntype = \"sphere\"\ncenter = [0.0, -2.0, 0.0]\nradius = 1e39\n",
               "[[colliders]][0]: sphere 0 size 1e+39"),
    "gravity": ("[[particles]]\npositions = [[0.0, 0.0, 0.0]]\n"
                "[[forces]]\ntype = \"gravity\"\ng = [0.0, 1.0, 0.0]\n"
                "[[forces]]\ntype = \"gravity\"\ng = [0.0, -1e39, 0.0]\n",
                "[[forces]][1]: gravity g -1e+39"),
    "planes": ("[[particles]]\npositions = [[0.0, 0.0, 0.0]]\n"
               "[[planes]]\npoint = [0.0, -1.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n"
               "[[planes]]\npoint = [0.0, -1e39, 0.0]\nnormal = [0.0, 1.0, 0.0]\n",
               "[[planes]]: planes points -1e+39"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_build_time_range_error_names_the_file_and_the_table(case, tmp_path):
    text, expected = CASES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    scene = load_scene(path)  # (valid as a file: the precision is the run's)
    builder = scene.builder(scene.size, 0)
    with pytest.raises(pd.SceneError) as got:
        builder.build(precision="float32")
    assert str(got.value).startswith(f"{path.name}: {expected}")
    assert builder.build(precision="float64").particle_count >= 1  # float64 holds them


def test_the_command_line_and_the_sweep_name_them_in_one_line(tmp_path, capsys):
    text, expected = CASES["grid_stiffness"]
    path = tmp_path / "stiff.toml"
    path.write_text(text)
    assert cli.main(["run", str(path), "--steps", "2", "--quiet"]) == 2
    assert cli.main(["sweep", str(path), "--worlds", "2", "--steps", "2", "--out", str(tmp_path / "sweep")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all(f"{path.name}: {expected}" in line for line in lines)


def test_a_builder_from_python_keeps_its_message(tmp_path):
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1, stiffness=1e39)
    with pytest.raises(pd.SceneError, match=r"^spring 0 has stiffness 1e\+39, beyond float32's range"):
        b.build()
