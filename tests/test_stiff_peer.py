"""benchmarks/stiff_peer.py at a small size: the table has a row per solver and material, every
time is positive, every error finite and small for a short run, and the corners Newton holds by
zero mass (and as inactive) are where ours are nailed, and so is the edge Newton's ``fix_left`` holds.

Oracle: the benchmark's own references (each solver against itself at a finer step), and our scene's
geometry (Newton's grid must lie on ours particle for particle).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

# Newton is imported by the tests that run (the benchmark script), not when the file is collected
pytestmark = pytest.mark.skipif(importlib.util.find_spec("newton") is None, reason="newton is not installed")

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("stiff_peer", ROOT / "benchmarks" / "stiff_peer.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_newton_grid_lies_on_ours_with_the_same_corners_fixed():
    peer = _script()
    size = 8
    model = peer.newton_model(size, "cpu")
    ours = peer.our_builder(size, "matched").build(device="cpu")
    np.testing.assert_allclose(model.particle_q.numpy(), ours.positions(), atol=1e-6)
    fixed = np.flatnonzero(model.particle_mass.numpy() == 0.0)
    np.testing.assert_array_equal(fixed, np.flatnonzero(ours.nailed))
    free = model.particle_mass.numpy()[model.particle_mass.numpy() > 0]
    np.testing.assert_allclose(free, ours.masses[~ours.nailed], rtol=1e-6)
    inactive = np.flatnonzero((model.particle_flags.numpy() & 1) == 0)  # ParticleFlags.ACTIVE cleared
    np.testing.assert_array_equal(inactive, fixed)


def test_newton_fix_left_is_our_edge_nailed():
    peer = _script()
    size = 8
    model = peer.newton_model(size, "cpu", "edge")
    ours = peer.our_builder(size, "newton", "edge").build(device="cpu")
    x = ours.positions()
    np.testing.assert_allclose(model.particle_q.numpy(), x, atol=1e-6)
    fixed = np.flatnonzero(model.particle_mass.numpy() == 0.0)
    np.testing.assert_array_equal(fixed, np.flatnonzero(ours.nailed))
    assert len(fixed) == size and np.allclose(x[fixed, 0], -0.5)  # the whole edge x = -0.5 m
    np.testing.assert_array_equal(np.flatnonzero((model.particle_flags.numpy() & 1) == 0), fixed)


@pytest.mark.slow  # about 15 s on two cores with Warp's kernel cache warm; Newton's VBD kernels compile in ~45 s
def test_table_at_size_16():
    peer = _script()
    args = argparse.Namespace(duration=2 / 60, cases=[("corners", "matched")], ref_refine=2, ref_max_steps=100_000,
                              ref_max_s=100.0, check_sizes=[16], max_semi_implicit_s=20.0, newton=True,
                              semi_implicit=True)
    rows = peer.measure(16, "cpu", args)
    assert [r["solver"] for r in rows] == ["particledyn", "newton-vbd", "newton-semi-implicit"]
    for r in rows:
        assert r["setup_s"] > 0 and r["stepping"] > 0 and r["steps"] >= 2, r
        # two frames from rest: every solver is close to its own finer run, and each reference to its check
        assert math.isfinite(r["error"]) and r["error"] < 1e-2, r
        assert math.isfinite(r["ref_error"]) and r["ref_error"] < 1e-2, r
        assert r["vbd_ratio"] > 0
    vbd = rows[1]
    assert vbd["vbd_ratio"] == 1.0 and vbd["steps"] == 2 * peer.VBD_SUBSTEPS
    text = peer.table(rows, "cpu", 2 / 60)
    assert text.count("\n| 16 |") == 3
