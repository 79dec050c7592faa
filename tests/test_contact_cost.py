"""benchmarks/contact_cost.py's bookkeeping: the occupancy arithmetic and the cloths' spring walks.

Oracles: sm_90's occupancy rule worked by hand (64 K registers an SM, allocated 256 a warp, 64 warps); the
ELL layout's packing limit (127 parameter classes) against a NumPy count of the draped cloth's distinct
rest lengths.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import contact_cost as cc  # noqa: E402


@pytest.mark.parametrize("registers, blocks", [(30, 8), (32, 8), (40, 6), (48, 5), (55, 4), (56, 4), (64, 4),
                                               (65, 3), (72, 3), (80, 3), (96, 2), (128, 2), (162, 1)])
def test_blocks_of_256_an_sm_follow_the_register_file(registers, blocks):
    per_thread = -(-registers // 8) * 8  # 256 a warp = 8 a thread
    assert cc.blocks_per_sm(registers) == blocks == min(65536 // (per_thread * 256), 8)


def test_a_draped_cloth_has_too_many_rest_lengths_for_the_packed_ell_slot():
    # one parameter class per rest length: the GPU walks the ELL slots with the rest lengths beside them
    # ("ell-rest"; the CSR walk where the rest lengths per slot are turned off)
    size = 12
    flat = cc.cloth_on("box", size, None, collider=False).build()
    draped = cc.cloth_on("sphere", size, None, collider=False).build()
    assert cc.spring_walk(flat, cpu=False).startswith("ell/")
    walk, classes = cc.spring_walk(draped, cpu=False).split("/")
    springs = next(f for f in draped.forces if f.name == "springs")
    distinct = len(np.unique(np.stack([springs.stiffness, springs.damping, springs.rest_length], 1), axis=0))
    assert int(classes) == distinct > 127 and walk == "ell-rest"
    springs.slot_rest = False
    assert cc.spring_walk(draped, cpu=False) == f"csr/{distinct}"
    assert cc.cloth_of("mesh") == cc.cloth_of("sdf") == cc.cloth_of("sphere-40r") == "sphere"
    assert cc.cloth_of("box") == cc.cloth_of("none") == "flat"


def test_quantized_drape_runs_the_ell_walk_within_its_stated_prestress():
    b = cc.cloth_on("sphere", 16, None, collider=False)
    exact = np.concatenate(b._spring_rest).copy()
    change = cc.quantize_rest_lengths(b)
    rounded = np.concatenate(b._spring_rest)
    assert change == pytest.approx(np.max(np.abs(rounded - exact) / exact)) and 0.0 < change < 0.01
    walk, classes = cc.spring_walk(b.build(), cpu=False).split("/")
    assert walk == "ell" and int(classes) <= cc.QUANTIZED_CLASSES
