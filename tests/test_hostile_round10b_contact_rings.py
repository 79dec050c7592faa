"""Self-contact's spring-exclusion lists with many rings. ``self_contact(rings=100)`` on a 60 x 60 cloth was
still building its lists after 5 minutes: each ring's pairs were merged into all pairs so far by
``np.union1d`` (NumPy's hashed unique: ~0.7 s a ring on a 30 x 30 cloth, 18 s for rings=30). Now each ring's
pairs are looked up in a table of the pairs reached (a sorted merge where n^2 is large): 60 x 60 with
rings=100 builds in seconds; lists beyond ``MAX_EXCLUDED`` entries are refused, naming the rings."""

import time

import numpy as np
import pytest

import particledyn as pd
from particledyn.forces import contact
from particledyn.forces.contact import exclusion_lists


def cloth_pairs(n):
    b = pd.Builder()
    b.add_cloth_grid(n, n, 0.01, mass=0.01, stiffness=100.0)
    s = b.build(precision="float64")
    return np.concatenate([np.asarray(f.ends).reshape(-1, 2) for f in s.forces if getattr(f, "ends", None) is not None]), s.particle_count


def hops(pairs, n):
    """All pairs' hop counts by SciPy's breadth-first shortest paths (an independent oracle)."""
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    sparse = pytest.importorskip("scipy.sparse")
    a = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    return csgraph.shortest_path(a, directed=False, unweighted=True)


@pytest.mark.parametrize("dense", [True, False])
def test_many_rings_are_the_pairs_within_that_many_hops_and_quick(dense, monkeypatch):
    if not dense:
        monkeypatch.setattr(contact, "_DENSE_PAIRS", 0)
    pairs, n = cloth_pairs(30)
    d = hops(pairs, n)
    start = time.perf_counter()
    offsets, excluded = exclusion_lists(pairs, n, 30)
    took = time.perf_counter() - start
    want = (d <= 30) & (d > 0)
    assert np.array_equal(np.diff(offsets), want.sum(axis=1))
    rows = np.repeat(np.arange(n), np.diff(offsets))
    got = np.zeros((n, n), dtype=bool)
    got[rows, excluded] = True
    assert np.array_equal(got, want)
    assert all(np.all(np.diff(excluded[offsets[i]:offsets[i + 1]]) > 0) for i in (0, n // 2, n - 1))
    assert took < 6.0, took  # (was ~18 s: a hashed union per ring)


def test_rings_spanning_a_60_by_60_cloth_build_in_seconds():
    pairs, n = cloth_pairs(60)
    start = time.perf_counter()
    offsets, excluded = exclusion_lists(pairs, n, 100)
    assert time.perf_counter() - start < 60.0  # (was still running after 5 minutes)
    assert offsets[-1] == n * (n - 1)  # (100 hops span the cloth: each particle excludes all others)


def test_lists_beyond_the_limit_are_refused_naming_the_rings(monkeypatch):
    monkeypatch.setattr(contact, "MAX_EXCLUDED", 100_000)
    b = pd.Builder()
    b.add_cloth_grid(40, 40, 0.01, mass=0.01, stiffness=100.0)
    b.self_contact(0.005, rings=100)
    s = b.build(precision="float64")
    with pytest.raises(pd.SceneError, match=r"self_contact: rings=100 excludes at least \d+ \(particle, partner\) "
                                            r"pairs .*more than the 100000 the lists hold .*give fewer rings"):
        s.run(pd.SymplecticEuler(), 1e-4, 1)
