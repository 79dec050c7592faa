"""``Scene.builder(size, seed)`` (a built-in or a scene file's scene, through the library) with a seed
that is not an integer >= 0. It was ``int(seed)``: ``seed=1.5`` and ``1.9`` built seed 1's scene,
``True`` and ``"1"`` too (coerced, in silence), ``np.timedelta64(1)`` was taken, and ``-1`` was NumPy's
``ValueError: expected non-negative integer``. The command line's ``--seed`` and a scene file's
``seed`` were checked; now the library's is too, as they are."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenes import get_scene


@pytest.mark.parametrize("seed,match", [(1.5, "must be an integer, got 1.5"), (True, "must be an integer, got True"),
                                        ("1", "must be an integer, got '1'"), (np.timedelta64(1), "must be an integer"),
                                        (-1, "must be >= 0, got -1"), (2**70, "is beyond the 64-bit integer range")])
def test_a_seed_that_is_not_an_integer_at_least_0_is_refused(seed, match):
    with pytest.raises(pd.SceneError, match=rf"scene 'bouncing-balls': seed {match}"):
        get_scene("bouncing-balls").builder(seed=seed)


def test_integer_seeds_build_their_scenes():
    scene = get_scene("bouncing-balls")
    a = scene.builder(seed=np.int64(1)).build().get_state().numpy()
    b = scene.builder(seed=1).build().get_state().numpy()
    c = scene.builder(seed=2).build().get_state().numpy()
    assert (a == b).all() and not (a == c).all()
