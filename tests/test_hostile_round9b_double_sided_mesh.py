"""A mesh collider with two faces on the same corners: a double-sided sheet (each face also given wound
the other way, on the same vertices or on copies of them) or a face given twice. The sheet has no inside
the kernels can tell (the closest of two coincident faces is either, and their normals disagree):
particles dropped onto it from above fell through at about half of the places tried (11 of 20), in
silence, where the one-sided floor holds every one. Now such a mesh is refused, naming both faces."""

import numpy as np
import pytest

import particledyn as pd

FLOOR = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], dtype=float)
UP = np.array([[0, 2, 1], [0, 3, 2]])  # wound counter-clockwise seen from above: normal +y


def drop(vertices, faces, xz):
    b = pd.Builder()
    b.add_particle((xz[0], 0.3, xz[1]), mass=1.0)
    b.add_force(pd.Gravity((0, -9.81, 0)))
    b.add_mesh_collider(vertices, faces, restitution=0.0)
    s = b.build()
    s.run(pd.SymplecticEuler(), 1e-3, 600)
    return s.positions()[0]


def test_the_one_sided_floor_holds_every_particle():
    for xz in np.random.default_rng(1).uniform(-0.9, 0.9, size=(6, 2)):
        assert drop(FLOOR, UP, xz)[1] > -1e-3


@pytest.mark.parametrize("vertices,faces,match", [
    (FLOOR, np.vstack([UP, UP[:, ::-1]]), r"mesh 0: face 2 \(1, 2, 0\) lies on face 0 \(0, 2, 1\) \(wound the other "
                                          r"way: a double-sided sheet\)"),
    (np.vstack([FLOOR, FLOOR]), np.vstack([UP, UP[:, ::-1] + 4]), r"face 2 \(5, 6, 4\) lies on face 0 .*double-sided"),
    (FLOOR, np.vstack([UP, UP]), r"face 2 \(0, 2, 1\) lies on face 0 \(0, 2, 1\) \(a face given twice\)"),
    (FLOOR, np.array([[0, 3, 2, 1], [0, 1, 2, 3]]), r"face 1 \(0, 1, 2, 3\) lies on face 0 \(0, 3, 2, 1\)"),
])
def test_coincident_faces_are_refused_by_name(vertices, faces, match):
    with pytest.raises(pd.SceneError, match=match):
        pd.Builder().add_mesh_collider(vertices, faces)
