"""The builder: contract methods, cloth grids, validation errors and packaging."""

import os
import subprocess
import sys

import numpy as np
import pytest

import particledyn as pd


def test_add_particle_and_particles_indices():
    b = pd.Builder()
    assert b.add_particle((0, 0, 0)) == 0
    idx = b.add_particles(np.zeros((3, 3)), masses=[1, 2, 3])
    np.testing.assert_array_equal(idx, [1, 2, 3])
    assert b.add_particle((1, 1, 1), mass=2.0) == 4
    s = b.build()
    np.testing.assert_array_equal(s.masses, [1, 1, 2, 3, 2])


def test_spring_rest_defaults_to_current_distance():
    b = pd.Builder()
    b.add_particles([[0, 0, 0], [3, 4, 0], [0, 0, 1]])
    b.add_spring(0, 1, 10.0)
    b.add_springs([0], [2], 5.0, rest_length=[0.5])
    s = b.build(precision="float64")
    springs = s.forces[0]
    np.testing.assert_allclose(springs.rest_length, [5.0, 0.5])
    # at rest length spring 0 exerts nothing; spring 1 (stretched by 0.5) pulls 0 toward 2
    np.testing.assert_allclose(s.deriv_eval().numpy()[9:12], [0, 0, 2.5])


@pytest.mark.parametrize("plane,axes", [("xz", (0, 2)), ("xy", (0, 1)), ("yz", (1, 2))])
def test_cloth_grid_layout_and_springs(plane, axes):
    nx, ny, h = 5, 4, 0.1
    b = pd.Builder()
    grid = b.add_cloth_grid(nx, ny, h, origin=(1, 2, 3), mass=0.2, stiffness=7.0, damping=0.3, plane=plane)
    assert grid.shape == (ny, nx)
    s = b.build(precision="float64")
    x = s.positions()
    np.testing.assert_allclose(x[grid[0, 0]], [1, 2, 3])
    step_col = np.zeros(3); step_col[axes[0]] = h
    step_row = np.zeros(3); step_row[axes[1]] = h
    np.testing.assert_allclose(x[grid[0, 1]] - x[grid[0, 0]], step_col)
    np.testing.assert_allclose(x[grid[1, 0]] - x[grid[0, 0]], step_row)
    springs = s.forces[0]
    structural = ny * (nx - 1) + nx * (ny - 1)
    shear = 2 * (nx - 1) * (ny - 1)
    bend = ny * (nx - 2) + nx * (ny - 2)
    assert springs.spring_count == structural + shear + bend
    ends = springs.ends
    np.testing.assert_allclose(springs.rest_length, np.linalg.norm(x[ends[:, 0]] - x[ends[:, 1]], axis=1))
    assert set(np.round(springs.rest_length / h, 6)) == {1.0, round(np.sqrt(2), 6), 2.0}
    np.testing.assert_allclose(s.masses, 0.2)
    assert s.triangles.shape == (2 * (nx - 1) * (ny - 1), 3)
    # a grid at rest exerts no forces
    np.testing.assert_allclose(s.deriv_eval().numpy(), 0.0, atol=1e-12)


def test_cloth_grid_without_shear_and_bend():
    b = pd.Builder()
    b.add_cloth_grid(4, 3, 1.0, shear=False, bend=False)
    assert b.spring_count == 3 * 3 + 4 * 2


@pytest.mark.parametrize("make,message", [
    (lambda b: b.add_particle((np.nan, 0, 0)), "particle 0 has a non-finite position"),
    (lambda b: b.add_particle((0, 0, 0), (0, np.inf, 0)), "particle 0 has a non-finite velocity"),
    (lambda b: b.add_particle((0, 0, 0), mass=-1.0), "particle 0 has mass -1.0"),
    (lambda b: b.add_particle((0, 0, 0), mass=0.0), "particle 0 has mass 0.0"),
])
def test_bad_particles_raise_scene_error(make, message):
    b = pd.Builder()
    make(b)
    with pytest.raises(pd.SceneError, match=message.replace("(", r"\(")):
        b.build()


def test_massless_nailed_particle_is_fine():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=0.0)
    b.add_particle((1, 0, 0))
    b.nail(0)
    b.add_spring(0, 1, 10.0)
    assert np.all(np.isfinite(b.build().deriv_eval().numpy()))


def test_bad_springs_raise_scene_error():
    b = pd.Builder()
    b.add_particles(np.eye(3))
    with pytest.raises(pd.SceneError, match="spring 0 joins particle 3 to particle 3"):
        b.add_spring(3, 3, 1.0)
    b.add_springs([0, 1], [1, 2], 1.0)
    with pytest.raises(pd.SceneError, match="spring 2 joins particle 1 to particle 7, but there are only 3"):
        b.add_springs([1], [7], 1.0)
    with pytest.raises(pd.SceneError, match="spring 3 joins particle 2 to particle 2"):
        b.add_springs([0, 2], [1, 2], 1.0)
    with pytest.raises(pd.SceneError, match="spring 2 has stiffness -5.0"):
        b.add_springs([0], [2], -5.0)
    with pytest.raises(pd.SceneError, match="spring 2 has rest length nan"):
        b.add_springs([0], [2], 1.0, rest_length=np.nan)
    with pytest.raises(pd.SceneError, match=r"nail: particle 9 does not exist \(particle_count = 3\)"):
        b.nail(9)
    with pytest.raises(pd.SceneError):
        pd.Drag(-1.0)
    with pytest.raises(pd.SceneError, match="force object"):
        b.add_force("gravity")


def test_bad_build_options():
    b = pd.Builder()
    with pytest.raises(pd.SceneError, match="no particles"):
        b.build()
    b.add_particle()
    with pytest.raises(pd.SceneError, match="unknown precision"):
        b.build(precision="float16")
    with pytest.raises(pd.SceneError, match="device 'tpu:3' is not available"):
        b.build(device="tpu:3")
    assert isinstance(pd.SceneError("x"), ValueError)


def test_nail_and_unnail_between_steps():
    b = pd.Builder()
    b.add_particle((0, 1, 0))
    b.add_force(pd.Gravity())
    s = b.build()
    solver = pd.SymplecticEuler()
    solver.step(s, 0.01)
    s.nail(0)
    y = s.positions()
    for _ in range(10):
        solver.step(s, 0.01)
    np.testing.assert_array_equal(s.positions(), y)
    s.unnail(0)
    solver.step(s, 0.01)
    assert s.positions()[0, 1] < y[0, 1]


def test_large_cloth_spring_counts_and_build():
    # 256 x 256: ~0.4 M springs (build time is measured by benchmarks, not asserted here)
    b = pd.Builder()
    grid = b.add_cloth_grid(256, 256, 0.01)
    b.nail(grid[0])
    assert b.spring_count == 2 * 256 * 255 + 2 * 255 * 255 + 2 * 256 * 254
    s = b.build()
    assert s.particle_count == 256 * 256 and s.forces[0].spring_count == b.spring_count
    assert s.forces[0].incidence.max_degree == 12  # 4 structural + 4 shear + 4 bend around an inner particle


def test_non_integer_indices_are_refused():
    b = pd.Builder()
    b.add_particles(np.eye(3))
    with pytest.raises(pd.SceneError, match="add_springs: i must be integers, got 0.5"):
        b.add_springs([0.5], [1], 1.0)
    with pytest.raises(pd.SceneError, match="must be integers, got 1.5"):
        b.nail(1.5)
    with pytest.raises(pd.SceneError, match=r"angle spring 0 uses particles \(0, 1, 9\), but there are only 3"):
        b.add_angle_springs([0], [1], [9], 1.0)
    with pytest.raises(pd.SceneError, match="add_springs: i must be integers, got 0.0"):
        b.add_springs(np.array([0.0]), np.array([2.0]), 1.0)  # no float, not even a whole one
    b.add_springs(np.array([0], dtype=np.int32), np.array([2], dtype=np.uint8), 1.0)  # any integer dtype
    assert b.spring_count == 1


def test_import_does_not_import_rerun_and_no_top_level_kernels(tmp_path):
    code = ("import sys, importlib.util, particledyn, particledyn.kernels.forces.springs; "
            "assert 'rerun' not in sys.modules, 'rerun imported'; "
            "assert importlib.util.find_spec('kernels') is None, 'top-level kernels importable'; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": ""})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
