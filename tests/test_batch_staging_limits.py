"""The shared form's staged tables past STAGE_MAX_ELEMENTS (particledyn.batch.compose_batch): a spring
network's springs each of their own rest length (more classes than a table may stage) read their
tables in place, gravity and drag still staged, and world i gives the bits of the same scene run
alone (the oracle)."""

import re

import numpy as np

import particledyn as pd
from particledyn import batch as batch_module
from particledyn.scenes.network import spring_network


def test_a_networks_tables_past_the_limit_are_read_in_place_with_the_solo_bits(monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    b = spring_network(120, neighbours=4)
    batch = pd.Batch(b, 2, {"stiffness_scale": np.array([0.5, 2.0])}, device="cpu", shared_state=True)
    comp = batch.shards[0].comp
    call = comp.source[comp.source.index("def particle_force_staged"):]
    springs = re.search(r"term0\(([^)]*)\)", call).group(1)
    assert "T.t0_" not in springs  # no spring table staged: one of them is past the limit
    assert comp.value.t0_rest.shape[0] > batch_module.STAGE_MAX_ELEMENTS
    assert "term1(T.t1_g," in call and "term2(T.t2_k," in call and comp.staged_size == 3 + 1
    batch.run("symplectic-euler", 1e-4, 3)
    for i in range(2):
        bi, _ = batch.world_builder(i)
        s = bi.build(device="cpu")
        s.check_stability = False
        s.run(pd.SymplecticEuler(), 1e-4, 3)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
