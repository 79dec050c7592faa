"""A mesh collider is float32 (its Warp mesh and face grid): one scaled so small that its faces collapse
in float32 (scale 1e-300: every corner rounds to 0), or whose vertices leave float32's range, is refused
naming the collider and the face (it collided with nothing, in silence, after NumPy's "invalid value
encountered in divide" in face_grid)."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

import particledyn as pd

# a tetrahedron of unit legs, wound outwards
TETRA = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
FACES = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
TINY = float(np.finfo(np.float32).tiny)


def scene(vertices):
    b = pd.Builder()
    b.add_particle((2.0, 2.0, 2.0))
    b.add_mesh_collider(vertices, FACES)
    return b


@pytest.mark.parametrize("scale", [1e-300, 1e-45, 1e-20])
def test_a_mesh_collapsed_in_float32_is_refused_naming_the_collider(scale):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match=r"mesh 0: face 0 \(0, 2, 1\) collapses in float32"):
            scene(scale * TETRA)


def test_both_sides_of_the_float32_limit():
    # face 0's edges in float32: squared lengths 1, 2, 1 (times s^2): a sum of 4 s^2 against float32's tiny
    s = np.sqrt(TINY / 4)
    below = np.nextafter(np.float32(s), np.float32(0)) * 0.99
    with pytest.raises(pd.SceneError, match="collapses in float32"):
        scene(float(below) * TETRA)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        system = scene(1e-18 * TETRA).build()  # (4e-36 m^2: normal) builds, and steps without a warning
        system.run(pd.SymplecticEuler(), 1e-3, 2)


def test_a_vertex_beyond_float32s_range_is_refused():
    with pytest.raises(pd.SceneError, match=r"mesh 0: vertex 1 \(1e\+39, 0.0, 0.0\) is beyond float32's range"):
        scene(1e39 * TETRA)


def test_the_cli_names_the_collider_in_one_line(tmp_path):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    f = tmp_path / "s.toml"
    f.write_text('[[particles]]\nposition = [2, 2, 2]\n[[colliders]]\ntype = "mesh"\nfile = "t.obj"\n'
                 'scale = 1e-300\n')
    out = subprocess.run([sys.executable, "-m", "particledyn", "run", str(f), "--steps", "1"], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "collapses in float32" in lines[0], out.stderr
