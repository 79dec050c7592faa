"""``particledyn run rope --seed 5`` (hanging-cloth, stiff-cloth, a scene file without ``random``
tables; ``sweep rope --seed 5``; a sweep file's ``seed``) ran and said nothing: those scenes have no
randomness, so the seed changed nothing. Now it is refused in one line; a scene with randomness takes
its seed as before (the oracle: its arrays differ between two seeds)."""

import numpy as np
import pytest

import particledyn.cli as cli
from hostile import one_error_line
from particledyn.scenes import get_scene


@pytest.mark.parametrize("name", ["rope", "hanging-cloth", "stiff-cloth"])
def test_a_scene_without_randomness_is_the_same_at_any_seed(name):  # (what makes the option do nothing)
    a, b = (get_scene(name).builder(4, seed).build(device="cpu").get_state().numpy() for seed in (0, 5))
    assert np.array_equal(a, b)


@pytest.mark.parametrize("argv", [["run", "rope", "--size", "4", "--steps", "2", "--seed", "5", "-q"],
                                  ["run", "hanging-cloth", "--size", "3", "--steps", "2", "--seed", "0", "-q"],
                                  ["sweep", "rope", "--size", "4", "--worlds", "2", "--vary", "drag=0:1", "--steps", "2",
                                   "--seed", "5", "-q"]])
def test_a_seed_that_changes_nothing_is_refused(argv, capsys, tmp_path):
    if argv[0] == "sweep":
        argv = argv + ["--out", str(tmp_path / "sweep")]
    assert cli.main(argv) == 2
    line = one_error_line(capsys)
    assert "has no randomness" in line and "--seed" in line, line
    assert capsys.readouterr().out == ""


def test_a_scene_file_without_random_tables(tmp_path, capsys):
    path = tmp_path / "two.toml"
    path.write_text("[scene]\nsteps = 2\n[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n")
    assert cli.main(["run", str(path), "--seed", "3", "-q"]) == 2
    assert "--seed 3: the scene two has no randomness" in one_error_line(capsys)
    path.write_text("[scene]\nsteps = 2\n[[particles]]\nrandom = { count = 3, low = [0, 0, 0], high = [1, 1, 1] }\n")
    assert cli.main(["run", str(path), "--seed", "3", "-q"]) == 0


def test_a_sweep_file_seed_is_named(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nscene = "rope"\nworlds = 2\nsteps = 2\nseed = 4\nsize = 4\n[sweep.vary]\ndrag = "0:1"\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "-q"]) == 2
    assert f"{path}: [sweep].seed 4: the scene rope has no randomness" in one_error_line(capsys)


@pytest.mark.parametrize("name", ["bouncing-balls", "cloth-drop"])
def test_a_scene_with_randomness_takes_its_seed(name):
    assert cli.main(["run", name, "--size", "3", "--steps", "1", "--seed", "7", "-q"]) == 0
    a, b = (get_scene(name).builder(3, seed).build(device="cpu").get_state().numpy() for seed in (0, 7))
    assert not np.array_equal(a, b)


def test_a_scene_files_own_seed_without_random_tables_is_refused(tmp_path):
    from particledyn import SceneError
    from particledyn.scenefile import load_scene

    path = tmp_path / "fixed.toml"
    path.write_text("[scene]\nseed = 3\n[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n")
    with pytest.raises(SceneError, match=r"fixed\.toml: \[scene\]\.seed is 3, but the scene has no random tables"):
        load_scene(path)
    path.write_text("[scene]\nseed = 3\n[[particles]]\npositions = [[0, 0, 0]]\n"
                    "random_velocity = { low = [0, 0, 0], high = [1, 1, 1] }\n")
    assert load_scene(path).seed == 3
