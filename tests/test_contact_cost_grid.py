"""benchmarks/contact_cost.py's grid-cloth rows ("sphere-grid"): the bare step's own cloth laid onto the shape.

Oracles: the flat cloth's springs and masses (the "none" row's cloth, built apart), the sphere's closed-form
distance for the laid half, and the ELL walk's class count of the flat grid.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import contact_cost as cc  # noqa: E402


def test_the_grid_cloth_on_the_sphere_is_the_bare_steps_cloth_laid_onto_it():
    size = 16
    flat = cc.cloth_on("none", size, None)
    grid = cc.cloth_on("sphere-grid", size, None, collider=False)
    for name in ("_spring_rest", "_spring_ks", "_spring_kd", "_mass"):
        np.testing.assert_array_equal(np.concatenate(getattr(grid, name)), np.concatenate(getattr(flat, name)))
    x = np.concatenate(grid._pos)
    on = x[:, 0] < 0.0
    d = np.linalg.norm(x - np.array([-0.25, -cc.R, 0.0]), axis=1) - cc.R
    assert np.abs(d[on]).max() < 1e-12 and on.mean() == 0.5
    np.testing.assert_array_equal(x[:, [0, 2]], np.concatenate(flat._pos)[:, [0, 2]])
    system = cc.cloth_on("sphere-grid", size, None).build()
    assert cc.spring_walk(system, cpu=False) == cc.spring_walk(flat.build(), cpu=False)
    assert cc.spring_walk(system, cpu=False).startswith("ell/")
    assert [type(c).__name__ for c in system.colliders] == ["Sphere"]
    assert cc.cloth_of("sphere-grid") == "flat" and cc.shape_of("sphere-grid") == "sphere"
    assert cc.on_shape("sphere-grid", x, len(x)) == 0.5
