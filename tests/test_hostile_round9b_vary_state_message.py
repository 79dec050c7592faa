"""``pd.Batch(b, W, vary={"x0": ...})`` (or ``v0``, or ``batch.set``) with a non-finite entry. The refusal
named the world and then printed every row of that world's positions: a 1024 x 1024 cloth's world made
a message of ~40 MB, and the particle was left to find. Now it names the world and the particle, with
that particle's row alone."""

import numpy as np
import pytest

import particledyn as pd


def cloth(n):
    b = pd.Builder()
    b.add_cloth_grid(n, n, 0.01, mass=0.001, stiffness=10.0)
    return b


@pytest.mark.parametrize("key", ["x0", "v0"])
def test_a_non_finite_state_entry_names_its_world_and_particle(key):
    b = cloth(64)
    s = b.build()
    rows = np.broadcast_to(s.positions() if key == "x0" else s.velocities(), (3, 64 * 64, 3)).astype(np.float64)
    rows = rows.copy()
    rows[2, 1234, 1] = np.nan
    with pytest.raises(pd.SceneError) as info:
        pd.Batch(b, 3, vary={key: rows})
    text = str(info.value)
    assert text.startswith(f"vary '{key}': world 2, particle 1234 has [") and "nan" in text
    assert len(text) < 200
    batch = pd.Batch(b, 3, vary={key: np.where(np.isnan(rows), 0.0, rows)})
    with pytest.raises(pd.SceneError, match=rf"vary '{key}': world 2, particle 1234 has"):
        batch.set(key, rows)
