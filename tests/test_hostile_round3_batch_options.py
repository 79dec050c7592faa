"""``pd.Batch``'s own options given the wrong type: ``shared_state="no"`` is truthy and forced the shared-memory form
(as ``overwrite="no"`` once replaced a recording), ``graph_steps=3`` ran as 2, ``1.5`` and ``-4`` as 0 (no graphs)
and ``"a"`` was a ValueError, and ``devices="cpu"`` was read as the three devices 'c', 'p', 'u' ("3 devices for 2
worlds"). Each is now a SceneError naming the option."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth


@pytest.mark.parametrize("options,says", [
    ({"shared_state": "no"}, "Batch: shared_state must be true or false, got 'no'"),
    ({"shared_state": 0}, "Batch: shared_state must be true or false, got 0"),
    ({"graph_steps": 3}, "Batch: graph_steps must be even"),
    ({"graph_steps": 1.5}, "Batch: graph_steps must be an integer, got 1.5"),
    ({"graph_steps": -4}, "Batch: graph_steps must be >= 0, got -4"),
    ({"graph_steps": "a"}, "Batch: graph_steps must be an integer, got 'a'"),
    ({"devices": "cpu"}, "Batch: devices must be a list of device names, got 'cpu'"),
])
def test_an_option_of_the_wrong_type_is_refused(options, says):
    with pytest.raises(pd.SceneError, match=rf"^{says}"):
        pd.Batch(small_cloth(), 2, **options)


@pytest.mark.parametrize("options", [{"shared_state": None}, {"shared_state": True}, {"shared_state": np.bool_(False)},
                                     {"graph_steps": 0}, {"graph_steps": 8}, {"devices": ["cpu", "cpu"]},
                                     {"devices": ("cpu",)}])
def test_the_documented_values_run_and_give_the_same_bits(options):
    plain = pd.Batch(small_cloth(), 2)
    batch = pd.Batch(small_cloth(), 2, **options)
    for b in (plain, batch):
        b.run("symplectic-euler", 1e-3, 20)
    assert np.array_equal(plain.positions(1), batch.positions(1))
