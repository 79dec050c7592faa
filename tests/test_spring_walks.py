"""The springs' ELL walk with the rest lengths per slot (kernels/forces/spring_walks.py's ``..._ell_rest``).

Oracles: the spring list itself (each particle's slots hold exactly its springs, their (ks, kd, r)), and
a world run alone (a batch's worlds on the walk that the batch picks, bit for bit). The walks' bits
against the reference are in tests/test_fastpath.py (the layouts' tests).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_fastpath import mesh_cloth

import particledyn as pd


def springs_of(system) -> pd.Springs:
    return next(f for f in system.forces if isinstance(f, pd.Springs))


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_slots_hold_each_particles_springs_with_their_rest_lengths(precision, monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", "ell")
    system = mesh_cloth(precision)
    s, n = springs_of(system), system.particle_count
    assert s.class_count > 127 and s.walk(system) == "ell-rest"
    width, slots, rest, ks, kd = s._ell_slots(system)
    slots, rest = slots.numpy().reshape(width, n), rest.numpy().reshape(width, n)
    ks, kd = ks.numpy(), kd.numpy()
    assert rest.dtype == np.dtype(precision) and len(ks) == len(kd) <= 127 and width % 4 == 0
    full = slots >= 0
    assert (rest[~full] == 0).all()
    k, i = np.nonzero(full)
    j, c = slots[k, i] & 0xFFFFFF, slots[k, i] >> 24
    got = np.stack([i, j, ks[c], kd[c], rest[k, i]], axis=1)
    a, b = s.ends[:, 0], s.ends[:, 1]
    p = np.dtype(precision).type
    params = [s.stiffness.astype(p), s.damping.astype(p), s.rest_length.astype(p)]
    want = np.concatenate([np.stack([a, b, *params], axis=1), np.stack([b, a, *params], axis=1)])
    order = lambda t: t[np.lexsort(t.T[::-1])]  # noqa: E731
    np.testing.assert_array_equal(order(got), order(want))
    # each particle's slots in its springs' (CSR) order, its full slots first
    assert (np.diff(full.astype(int), axis=0) <= 0).all()
    offsets = s.incidence.offsets.numpy()
    other = s._slot_other.numpy()
    for q in (0, n // 2, n - 1):
        np.testing.assert_array_equal(j[i == q][np.argsort(k[i == q])], other[offsets[q]:offsets[q + 1]])


def test_more_than_127_stiffness_damping_pairs_fall_back_to_csr(monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", "ell")
    system = mesh_cloth()
    s = springs_of(system)
    s.stiffness = s.stiffness + np.arange(s.spring_count)  # every spring its own ks
    s._pairs = None
    s._ell = {}
    assert s.walk(system) == "csr" and s._ell_slots(system) is None


def mesh_builder():
    b = pd.Builder()
    rng = np.random.default_rng(3)
    u, w = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    vertices = np.stack([0.1 * u, np.ones_like(u, dtype=float), 0.1 * w], axis=-1).reshape(-1, 3)
    vertices = vertices + 0.01 * rng.standard_normal(vertices.shape)
    q = (np.arange(5)[:, None] * 6 + np.arange(5)[None, :]).reshape(-1)
    g = b.add_cloth_mesh(vertices, np.stack([q, q + 6, q + 7, q + 1], axis=1), density=5.0, stiffness=300.0,
                         damping=0.05, bend_stiffness=20.0)
    b.nail([g[0], g[5]])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("vary, walk", [({"drag": [0.0, 0.01]}, "ell-rest"),
                                        ({"stiffness_scale": [0.5, 2.0]}, "csr")],
                         ids=["template-springs", "scaled-springs"])
@pytest.mark.parametrize("solver", ["symplectic-euler", "implicit-euler"])
def test_a_batch_of_a_mesh_cloth_walks_a_valid_layout_and_equals_its_worlds_alone(vary, walk, solver, monkeypatch):
    # the GPU's walks, on the CPU: the batch's rows of scaled springs are per parameter class, so where
    # the springs are scaled the batch keeps the class-indexed (CSR) walk; else the rest lengths per slot
    monkeypatch.setitem(pd.Springs.layouts, "cpu", "ell")
    b = mesh_builder()
    b.add_force(pd.Drag(0.001))
    assert springs_of(b.build()).class_count > 127
    batch = pd.Batch(b, 2, vary, device="cpu")
    template = batch.shards[0].template
    assert springs_of(template).walk(template) == walk
    batch.run(solver, 1e-3, 12)
    for i in range(2):
        wb, _ = batch.world_builder(i)
        s = wb.build(device="cpu")
        assert springs_of(s).walk(s) == "ell-rest"
        s.run(pd.make_solver(solver), 1e-3, 12)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
    assert not np.array_equal(batch.positions(0), batch.positions(1))
