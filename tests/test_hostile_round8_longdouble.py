"""``np.longdouble`` (float128 on x86-64 Linux) values beyond float64's range. The checks ran on the
long doubles, where 1e400 is finite, and the cast to float64 came after: ``pd.Gravity(np.array([0,
-1e400, 0], dtype=np.longdouble))`` kept g = (0, -inf, 0), in silence; a position, a stiffness or a
vary value reached the build's check as ``inf`` after NumPy's ``RuntimeWarning: overflow encountered in
cast``, and a mass went on as inf. Now a value that is finite as given but beyond float64's range is
refused by name where it is given, with no NumPy warning; long doubles within float64 still pass."""

import warnings

import numpy as np
import pytest

import particledyn as pd
from hostile import two_particles

BIG = np.longdouble(10) ** 400

if not np.isfinite(BIG):
    pytest.skip("np.longdouble is float64 on this platform", allow_module_level=True)


@pytest.mark.parametrize("call,match", [
    (lambda: pd.Gravity(np.array([0, -BIG, 0])), r"beyond float64's range"),
    (lambda: pd.Builder().add_particle(np.array([BIG, 0, 0]), mass=1.0), r"add_particle: position .*beyond float64's range"),
    (lambda: pd.Builder().add_particle((0, 0, 0), mass=BIG), r"add_particle: mass must be a finite number"),
    (lambda: two_particles().add_springs([0], [1], np.array([BIG])), r"add_springs: stiffness .*beyond float64's range"),
    (lambda: pd.Batch(two_particles(), 2, vary={"drag": np.array([0, BIG])}), r"vary 'drag'.*beyond float64's range"),
])
def test_a_long_double_beyond_float64_is_refused_where_given(call, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (NumPy's overflow warning came first)
        with pytest.raises(pd.SceneError, match=match):
            call()


def test_long_doubles_within_float64_pass():
    g = pd.Gravity(np.array([0, -9.81, 0], dtype=np.longdouble))
    assert np.asarray(g.g, dtype=np.float64).tolist() == [0.0, -9.81, 0.0]
    b = pd.Builder()
    b.add_particle(np.array([1, 2, 3], dtype=np.longdouble), mass=np.longdouble(2))
    assert b.particle_count == 1
