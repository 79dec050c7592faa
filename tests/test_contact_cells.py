"""Self-contact's cell table, a counting sort: each particle's place among its cell's (an integer atomic on the
cell's count, bin_points), the counts' exclusive scan (the cells' starts) and the particles placed in cell order
(scatter_sorted). The oracles: NumPy's stable sort of the keys and its lower bound of every cell."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels.forces import contact as kernels


def keys_of(case, cells, n, rng):
    if case == "spread":
        return rng.integers(0, cells, n)
    if case == "clustered":  # a few hashed rows of consecutive cells, long empty runs between them (a cloth)
        rows = rng.integers(0, cells - 40, 5)
        return (rows[rng.integers(0, 5, n)] + rng.integers(0, 40, n)) % cells
    if case == "one-cell":
        return np.full(n, 1234)
    return np.where(rng.random(n) < 0.5, 0, cells - 1)


@wp.kernel
def places(keys: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32), rank: wp.array(dtype=wp.int32)):
    i = wp.tid()
    rank[i] = wp.atomic_add(count, keys[i], 1)  # (bin_points' count, on keys given)


@pytest.mark.parametrize("case", ["spread", "clustered", "one-cell", "first-and-last"])
def test_the_counting_sort_is_numpys_stable_sort_and_its_lower_bounds(case):
    cells, n = 1 << 12, 3000
    rng = np.random.default_rng(7)
    keys = keys_of(case, cells, n, rng).astype(np.int32)
    x = rng.normal(size=(n, 3)).astype(np.float32)
    k = wp.array(keys, dtype=wp.int32, device="cpu")
    count = wp.zeros(cells + 1, dtype=wp.int32, device="cpu")
    rank = wp.empty(n, dtype=wp.int32, device="cpu")
    wp.launch(places, dim=n, inputs=[k], outputs=[count, rank], device="cpu")
    start = wp.full(cells + 1, -7, dtype=wp.int32, device="cpu")
    wp.utils.array_scan(count, start, inclusive=False)
    ids, sorted_keys = (wp.full(n, -7, dtype=wp.int32, device="cpu") for _ in range(2))
    x_sorted = wp.zeros(n, dtype=wp.vec4, device="cpu")
    wp.launch(kernels.scatter_sorted, dim=n, inputs=[k, rank, start, wp.array(x, dtype=wp.vec3, device="cpu")],
              outputs=[ids, sorted_keys, x_sorted, count], device="cpu")
    assert not count.numpy().any()  # (every count back to 0 for the next build)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(start.numpy(), np.searchsorted(keys[order], np.arange(cells + 1), side="left"))
    np.testing.assert_array_equal(sorted_keys.numpy(), keys[order])
    # the CPU's atomics run in order: within a cell the particles keep theirs (a GPU's may differ, not the cells')
    np.testing.assert_array_equal(ids.numpy(), order)
    np.testing.assert_array_equal(x_sorted.numpy(), np.column_stack([x[order], np.zeros(n, np.float32)]))


def test_a_rebuild_places_every_particle_in_the_cell_of_its_build_position():
    b = pd.Builder()
    b.add_cloth_grid(24, 12, 0.01, origin=(0.0, 0.0, 0.0), mass=0.001, stiffness=100.0)
    b.add_cloth_grid(24, 12, 0.01, origin=(0.05, 0.0, 0.0075), mass=0.001, stiffness=100.0)
    b.self_contact(0.01)
    system = b.build(device="cpu")
    contact = system.forces[-1]
    rng = np.random.default_rng(3)
    v = wp.array(rng.normal(size=(system.particle_count, 3)), dtype=system.precision.vec3, device="cpu")
    for _ in range(2):  # (the second build's counts start from the first's zeroed counts)
        contact.rebuild(system, wp.array(system.positions(), dtype=system.precision.vec3, device="cpu"), v)
    keys, ids = contact._keys.numpy(), contact._ids.numpy()
    start = contact._cell_start.numpy()
    np.testing.assert_array_equal(np.sort(ids), np.arange(system.particle_count))
    assert np.all(np.diff(keys) >= 0)
    np.testing.assert_array_equal(start, np.searchsorted(keys, np.arange(contact._mask + 2), side="left"))
    # each particle's key is its build position's cell's (the hash of kernels.cell_key, in NumPy)
    y = contact._x_ref.numpy()[ids].astype(np.float64)
    c = np.floor(y * float(contact._inv_width)).astype(np.int64).astype(np.uint32)
    row = (c[:, 1] * np.uint32(kernels.ROW_HASH_Y)) ^ (c[:, 2] * np.uint32(kernels.ROW_HASH_Z))
    np.testing.assert_array_equal(keys, ((c[:, 0] + row) & np.uint32(contact._mask)).astype(np.int32))
    np.testing.assert_array_equal(contact._x_sorted.numpy()[:, :3], contact._x_ref.numpy()[ids])
