"""``pd.Batch(..., vary={key: values})`` of values ``validate.state_values`` refuses: ``parse_vary`` caught
the SceneError and raised its own "values must be numbers", except where the message held the words
"beyond float64's range" (a match on the error's text). Any other refusal lost its own words: a masked
array of numbers with a masked entry was called "not numbers". Now the check says it once, in the vary's
words, whatever the reason: no message is matched."""

import inspect

import numpy as np
import pytest

import particledyn as pd
import particledyn.batch as batch
from hostile import two_particles


@pytest.mark.parametrize("values,says", [
    (np.ma.masked_array([1.0, 2.0], mask=[0, 1]), r"vary 'drag': values has masked entries \(1 of 2\): fill them"),
    (["a", "b"], r"vary 'drag': values must be numbers, got \['a', 'b'\]"),
    ([True, 1.0], r"vary 'drag': values must be numbers, got \[True, 1\.0\]"),
    ([1 + 2j, 1], r"vary 'drag': values must be numbers"),
])
def test_each_refusal_says_its_own_reason(values, says):
    with pytest.raises(pd.SceneError, match=says):
        pd.Batch(two_particles(), 2, vary={"drag": values})


def test_a_masked_array_without_masked_entries_passes():
    builder = two_particles()
    builder.add_force(pd.Drag(0.1))
    plain = pd.Batch(builder, 2, vary={"drag": [0.5, 1.5]}, device="cpu")
    masked = pd.Batch(builder, 2, vary={"drag": np.ma.masked_array([0.5, 1.5], mask=[0, 0])}, device="cpu")
    assert masked.world_count == 2
    assert np.array_equal(masked.vary["drag"], plain.vary["drag"])


def test_no_error_text_is_matched():
    assert "in str(e" not in inspect.getsource(batch.parse_vary)
