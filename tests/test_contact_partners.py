"""Self-contact's partner search (``gather_partners``): each pair tested once, by its end first in cell order, and
appended to both lists through integer slot counters; the build's hashed exclusion test.

Oracles: NumPy membership in the sorted exclusion lists (every length: the hashed test's and the bisection's); the
brute-force partner sets of a crowded cloud in a tiny table (rows hashed onto shared entries and wrapping), whose
counts are the true partner counts even past the capacity (the overflow mark)."""

import os

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.forces import contact as contact_module
from particledyn.forces.contact import SelfContact
from particledyn.kernels.forces import contact as kernels
from test_contact_table import brute_force_lists, tiny_table  # noqa: F401 (the 16-entry table fixture)

H = 0.04


@wp.kernel
def membership(heads: wp.array(dtype=wp.vec4i), hashed: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32),
               excl: wp.array(dtype=wp.int32), owner: wp.array(dtype=wp.int32), query: wp.array(dtype=wp.int32),
               out: wp.array(dtype=wp.int32)):
    q = wp.tid()
    i = owner[q]
    out[q] = int(kernels.excluded_hashed(heads[i], hashed, offsets, excl, i, query[q]))


def test_the_hashed_exclusion_test_is_membership_for_every_list_length():
    rng = np.random.default_rng(11)
    lengths = np.r_[np.arange(0, 41), np.full(200, 12)]  # hashed up to _HASHED_MAX, bisection beyond
    lists = [np.sort(rng.choice(2**31 - 1, size=m, replace=False)) if m % 3 else np.sort(rng.choice(500, size=m, replace=False))
             for m in lengths]  # ids spread over the int32 range and packed near 0
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    excl = np.concatenate([*lists, [-1]]).astype(np.int32)
    heads, hashed = contact_module.hashed_exclusions(offsets, excl)
    fallback = heads[:, 0] == 0
    assert fallback[lengths > contact_module._HASHED_MAX].all() and not fallback[(lengths > 0) & (lengths <= 12)].any()
    for i, ids in enumerate(lists):  # each hashed list: its ids, reordered
        assert sorted(hashed[offsets[i]:offsets[i + 1]].tolist()) == ids.tolist()
    owner, query = [], []
    for i, ids in enumerate(lists):  # every member, its neighbours, beyond both ends, and random ids
        probe = np.concatenate([ids, ids - 1, ids + 1, [0, 1, 499, 500, 2**31 - 1], rng.integers(0, 2**31 - 1, 40)])
        owner += [i] * probe.size
        query += probe.tolist()
    owner, query = np.array(owner, dtype=np.int32), np.array(query, dtype=np.int32)

    def device(a, dtype=wp.int32):
        return wp.array(a, dtype=dtype, device="cpu")

    out = wp.zeros(query.size, dtype=wp.int32, device="cpu")
    wp.launch(membership, dim=query.size, inputs=[device(heads, wp.vec4i), device(np.append(hashed, -1)),
                                                  device(offsets), device(excl), device(owner), device(query)],
              outputs=[out], device="cpu")
    want = np.array([q in set(lists[i].tolist()) for i, q in zip(owner, query)], dtype=np.int32)
    np.testing.assert_array_equal(out.numpy(), want)
    assert lengths.sum() <= want.sum() < want.size  # every member probed, and non-members


def crowded(capacity):
    """A 5 x 5 patch and a cloud of 60 loose particles heaped over it (many partners a particle)."""
    rng = np.random.default_rng(5)
    b = pd.Builder()
    patch = b.add_cloth_grid(5, 5, 0.03, mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(patch.reshape(-1))
    b.add_particles(rng.uniform([0.0, 0.005, 0.0], [0.12, 0.06, 0.12], size=(60, 3)), None, 0.01)
    b.self_contact(H, stiffness=800.0, capacity=capacity)
    return b.build("cpu", "float32")


@pytest.mark.parametrize("capacity", [64, 3])
def test_each_pair_is_listed_at_both_ends_and_counts_are_the_true_partner_counts(tiny_table, capacity):
    system = crowded(capacity)
    contact = next(f for f in system.forces if isinstance(f, SelfContact))
    x = system.positions().astype(np.float32)
    contact.rebuild(system, wp.array(x, dtype=wp.vec3, device="cpu"))
    want = brute_force_lists(system, contact, x)
    counts = contact._partner_count.numpy()
    lists = contact._partners.numpy().reshape(-1, capacity)
    np.testing.assert_array_equal(counts, want.sum(axis=1))  # past the capacity too: each pair counted once an end
    assert (want.sum(axis=1) > 3).sum() > 10  # the heap crowds: capacity 3 overflows
    assert contact.overflowed() == int((counts > capacity).sum())
    for i in range(x.shape[0]):  # a test-side check of 85 lists
        row = lists[i, :min(counts[i], capacity)].tolist()
        assert len(set(row)) == len(row), i  # no partner twice
        assert set(row) <= set(np.flatnonzero(want[i]).tolist()), i
        if counts[i] <= capacity:
            assert set(row) == set(np.flatnonzero(want[i]).tolist()), i


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
def test_the_partner_search_compiles_for_sm90_under_its_register_cap(tmp_path):
    from particledyn.kernels.modules import overload

    system = crowded(24)
    contact = next(f for f in system.forces if isinstance(f, SelfContact))
    contact.rebuild(system, wp.array(system.positions(), dtype=wp.vec3, device="cpu"))
    offsets, excl = contact.exclusions(system)
    kernel = overload(kernels.gather_partners,
                      [contact._scalars[1], contact._inv_width, contact._mask, contact.capacity, offsets, excl,
                       *contact.hashed_exclusions(system), contact._cell_start, contact._ids, contact._x_sorted, contact._keys, contact._partners,
                       contact._partner_count, contact._flag, contact._shift, contact._centers, contact._builds])
    wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path / "partners", use_ptx=True)
    ptx = "".join(p.read_text() for p in (tmp_path / "partners").rglob("*.ptx"))
    assert "gather_partners" in ptx
    assert f".maxnreg {kernels.PARTNER_REGISTERS}" in ptx
