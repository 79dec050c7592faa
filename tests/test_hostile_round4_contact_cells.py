"""Self-contact cells so small against the scene's reach that the fast path's int32 cell coordinates,
floor(x / (h + margin)), overflow: a SceneError at build naming the thickness, the margin and the reach,
before anything is allocated (was NumPy's "invalid value in cast" and overflowing cell indices)."""

import warnings

import numpy as np
import pytest

import particledyn as pd

REACH = 1.0  # the farthest particle's distance from the origin [m]


def scene(thickness, margin=None):
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0.0, 0.0], [REACH, 0.0, 0.0], [0.0, -0.5, 0.0]]))
    b.self_contact(thickness, margin=margin)
    return b


@pytest.mark.parametrize("thickness, margin", [(1e-30, None), (1e-300, 1e-300), (1e-12, 1e-12)])
def test_cells_beyond_the_int32_coordinates_are_refused_naming_thickness_margin_and_reach(thickness, margin):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NumPy warning on the way
        with pytest.raises(pd.SceneError, match=rf"self_contact: thickness {thickness:g} m \+ margin "
                                                rf"{margin or thickness:g} m = .* reaches 1 m from the origin"):
            scene(thickness, margin).build()


def test_both_sides_of_the_limit():
    cell = REACH / 2**30  # 2^30 cells from the origin: refused; a little wider builds and steps
    with pytest.raises(pd.SceneError, match="int32 cell coordinates"):
        scene(cell / 2).build()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        system = scene(0.51 * cell).build()
        system.run(pd.SymplecticEuler(), 1e-3, 2)
    # no contact at this thickness: the particles move as free ones (no force at all)
    assert np.array_equal(system.positions(), np.array([[0.0, 0.0, 0.0], [REACH, 0.0, 0.0], [0.0, -0.5, 0.0]],
                                                       dtype=np.float32))



def test_cells_beyond_the_precisions_range_are_refused_even_at_the_origin():
    b = pd.Builder()
    b.add_particles(np.zeros((2, 3)))  # the reach is 0: any cell fits the coordinates, not float32's range
    b.self_contact(1e-45)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match=r"self_contact: thickness 1e-45 m \+ margin 1e-45 m = cells of 2e-45 m, "
                                                r"beyond float32's range"):
            b.build()
    b.build(precision="float64")  # float64 holds them
