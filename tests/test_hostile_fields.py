"""A vortex axis or a plane normal whose length leaves float64 (components 1e-300 or 1e300): refused
by name, with no NumPy warning; before, a vortex took an inf axis (1e-300) or a zero one (1e300: no
force at all, in silence)."""

import warnings

import numpy as np
import pytest

import particledyn as pd


@pytest.mark.parametrize("axis", [(0.0, 1e-300, 0.0), (0.0, 1e300, 0.0), (1e200, 1e200, 0.0)])
def test_a_vortex_axis_whose_length_leaves_float64_is_refused(axis):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pd.SceneError, match=r"vortex axis must have a finite, non-zero length"):
            pd.Vortex((0.0, 0.0, 0.0), axis=axis)


def test_a_vortex_axis_of_any_representable_length_is_a_unit_vector():
    for scale in (1e-150, 1.0, 1e150):
        v = pd.Vortex((0.0, 0.0, 0.0), axis=(0.0, 3.0 * scale, 4.0 * scale))
        np.testing.assert_allclose(v.axis, [0.0, 0.6, 0.8], rtol=1e-15)


@pytest.mark.parametrize("normal", [(0.0, 1e-300, 0.0), (0.0, 1e300, 0.0)])
def test_a_plane_normal_near_the_limits_is_refused_without_a_warning(normal):
    b = pd.Builder()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # before: "RuntimeWarning: overflow encountered in dot" on the terminal
        with pytest.raises(pd.SceneError, match=r"plane 0: normal must have a finite, non-zero length"):
            b.add_plane((0.0, 0.0, 0.0), normal)
