"""Hostile round 6: a misspelled keyword argument to a builder method (``add_sphere(...,
thicknes=0.1)``) or to a solver (``pd.BDF2(foo=1)``) was Python's TypeError, BDF2's naming
``ImplicitEuler.__init__``: now a SceneError naming the method, the keyword and the accepted ones."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def _sdf(x: wp.vec3, t: float):
    return wp.length(x) - 1.0, wp.normalize(x)


def _calls(b):
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    return {
        "Builder.add_sphere": lambda: b.add_sphere((0, 0, 0), 1.0, thicknes=0.1),
        "Builder.add_box": lambda: b.add_box((0, 0, 0), (1, 1, 1), frction=0.1),
        "Builder.add_capsule": lambda: b.add_capsule((0, 0, 0), (1, 0, 0), 0.1, thicknes=0.1),
        "Builder.add_mesh_collider": lambda: b.add_mesh_collider(v, f, thicknes=0.1),
        "Builder.add_sdf_collider": lambda: b.add_sdf_collider(_sdf, thicknes=0.1),
        "Builder.add_cloth_grid": lambda: b.add_cloth_grid(3, 3, 0.1, mas=0.01),
        "Builder.add_cloth_mesh": lambda: b.add_cloth_mesh(v, f, densty=0.1),
        "Builder.self_contact": lambda: b.self_contact(0.01, stifness=10.0),
        "BDF2": lambda: pd.BDF2(foo=1),
        "ImplicitEuler": lambda: pd.ImplicitEuler(foo=1),
    }


@pytest.mark.parametrize("name", list(_calls(None)))
def test_an_unknown_keyword_is_a_scene_error_naming_it(name):
    b = pd.Builder()
    with pytest.raises(pd.SceneError) as e:
        _calls(b)[name]()
    msg = str(e.value)
    assert msg.startswith(name + ":"), msg
    assert "unknown keyword" in msg and "accepted:" in msg, msg
    assert b.particle_count == 0 and not b._colliders


def test_the_message_lists_the_accepted_keywords_and_a_near_miss():
    with pytest.raises(pd.SceneError) as e:
        pd.Builder().add_sphere((0, 0, 0), 1.0, thicknes=0.1)
    msg = str(e.value)
    assert "'thicknes'" in msg and "did you mean 'thickness'" in msg
    for k in ("radius", "restitution", "thickness", "contact_speed"):
        assert k in msg
    with pytest.raises(pd.SceneError, match="BDF2: .*'foo'.*tol"):
        pd.BDF2(foo=1)


def test_known_keywords_still_pass():
    b = pd.Builder()
    b.add_sphere(center=(0, 0, 0), radius=1.0, thickness=0.01, label="ball")
    b.add_cloth_grid(3, 3, 0.1, mass=0.01)
    assert pd.BDF2(tol=1e-5).name == "bdf2"
    assert pd.ImplicitEuler(max_iter=10) is not None
