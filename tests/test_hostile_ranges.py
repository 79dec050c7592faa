"""Values at the edge of the precision's range: refused by name, with advice that fits the precision,
and without a NumPy warning (the command line prints one line)."""

import warnings

import numpy as np
import pytest

import particledyn as pd


def test_a_spring_whose_length_overflows_float64_is_refused_without_a_warning_or_float64_advice():
    # particles 1e200 m apart: the squared distance overflows; before, NumPy printed a RuntimeWarning
    # and the error advised precision='float64' to a float64 scene
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [1e200, 0.0, 0.0]])
    b.add_spring(0, 1, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match="spring 0 has rest length inf") as info:
            b.build(precision="float64")
    assert "float64's range" in str(info.value) and "precision='float64'" not in str(info.value)


def test_float32_advice_still_names_float64():
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [1e39, 0.0, 0.0]])
    with pytest.raises(pd.SceneError, match=r"particle 1 has position 1e\+39, beyond float32's range .* "
                                            r"use precision='float64' or other units"):
        b.build()
    b.build(precision="float64")  # which holds it


@pytest.mark.parametrize("maker", ["cloth", "collider"])
def test_a_mesh_whose_squared_edges_overflow_is_refused_by_vertex(maker):
    vertices = 1e300 * np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0))
    add = b.add_cloth_mesh if maker == "cloth" else b.add_mesh_collider
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match=r"vertex 1 \(1e\+300, 0.0, 0.0\) is beyond 1e\+150 m from the origin"):
            add(vertices, [[0, 1, 2]])
            b.build(precision="float64")


def test_a_mesh_up_to_the_limit_is_taken():
    vertices = 0.5e150 * np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v, f = pd.meshes.check_mesh(vertices, [[0, 1, 2]])
    assert f.tolist() == [[0, 1, 2]]
