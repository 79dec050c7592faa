"""Self-contact's neighbour lists (the fast path): each list against a NumPy brute-force search, the
overflow fallback (the grid's cells walked per particle) against the reference's HashGrid search bit
for bit, and the rebuild criterion (a particle moved more than margin / 2, and the displacements spread
over more than the margin)."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.forces.contact import SelfContact, exclusion_lists

H, K, SPACING, DT = 0.04, 800.0, 0.05, 1e-3


def patches(capacity=24, precision="float32", nx=4):
    """Patch A nailed flat at y = 0; patch B above it (offset by half a cell), falling on it."""
    b = pd.Builder()
    a = b.add_cloth_grid(nx, nx, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    b.add_cloth_grid(nx, nx, SPACING, origin=(0.02, 0.06, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.self_contact(H, stiffness=K, damping=0.05, capacity=capacity)
    return b.build("cpu", precision)


def contact_of(system):
    return next(f for f in system.forces if isinstance(f, SelfContact))


def state(system):
    return np.concatenate([system.positions(), system.velocities()])


def test_each_list_is_the_brute_force_set_of_unjoined_partners_within_h_plus_margin():
    system = patches()
    system.run(pd.SymplecticEuler(), DT, 120)  # B has landed on A: lists hold partners from both patches
    contact = contact_of(system)
    x = contact._x_ref.numpy().astype(np.float64)  # the positions of the last build
    n = x.shape[0]
    pairs = np.concatenate([np.asarray(f.ends).reshape(-1, 2) for f in system.forces
                            if getattr(f, "ends", None) is not None])
    offsets, excl = exclusion_lists(pairs, n, contact.rings)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    counts = contact._partner_count.numpy()
    lists = contact._partners.numpy().reshape(n, contact.capacity)
    cutoff = np.float32(H + contact.margin)
    found_any_cross = False
    for i in range(n):  # a test-side oracle: plain loops over a 32-particle scene
        want = {j for j in range(n) if j != i and d[i, j] < cutoff and j not in set(excl[offsets[i]:offsets[i + 1]])}
        assert counts[i] >= 0
        assert set(lists[i, :counts[i]].tolist()) == want, i
        assert counts[i] == len(want)
        found_any_cross |= any((i < 16) != (j < 16) for j in want)
    assert found_any_cross


def test_overflowing_lists_walk_the_cells_and_keep_the_reference_bits():
    solver = pd.SymplecticEuler()
    ref = patches(capacity=1)
    for _ in range(150):
        solver.step(ref, DT)
    fast = patches(capacity=1)
    fast.run(solver, DT, 150)
    assert contact_of(fast).overflowed() > 0
    assert np.array_equal(state(fast), state(ref)), np.abs(state(fast) - state(ref)).max()
    roomy = patches(capacity=64)
    roomy.run(solver, DT, 150)
    assert contact_of(roomy).overflowed() == 0
    assert np.array_equal(state(roomy), state(ref))


def test_lists_are_rebuilt_once_two_particles_moved_the_margin_apart():
    """The criterion: the lists hold while every particle moved less than margin / 2, or while the
    displacements since the build fit a box of diagonal below the margin (no pair's distance changed by
    more); beyond both, rebuilt."""
    system = patches()
    solver = pd.SymplecticEuler()
    system.run(solver, DT, 1)
    contact = contact_of(system)
    built = contact.rebuilds
    x, v = system.positions(), system.velocities()

    def nudged(dx):
        nudge = np.zeros_like(x)
        nudge[20, 0] = dx * contact.margin
        system.set_state(np.concatenate([x + nudge, np.zeros_like(v)]))
        system.run(solver, DT, 1)
        return contact.rebuilds - built

    assert nudged(0.45) == 0  # less than margin / 2 (and a step's drift): the lists hold
    assert nudged(0.9) == 0  # one particle 0.9 margin from where it was built, the others still: they hold
    assert nudged(1.1) == 1  # 1.1 margin: two particles may have closed in by more than the margin: rebuilt


@pytest.mark.parametrize("capacity", [24, 1])
def test_a_cloth_moved_as_a_whole_keeps_its_lists_and_the_reference_bits(capacity):
    """Every particle moved by the same 15.6 margins: no pair's distance changed, so no rebuild, and the
    forces (the lists', or with capacity 1 the overflow walk's cells, shifted by the displacement) are the
    reference's bit for bit (its own HashGrid search at the moved positions)."""
    solver = pd.SymplecticEuler()
    fast, ref = patches(capacity=capacity), patches(capacity=capacity)
    fast.run(solver, DT, 100)
    for _ in range(100):
        solver.step(ref, DT)
    assert np.array_equal(state(fast), state(ref))
    contact = contact_of(fast)
    built = contact.rebuilds
    moved = state(fast)
    n = fast.particle_count
    moved[:n] += np.array([3.0, -1.5, 2.0]) * contact.margin * 4.0  # 15.6 margins, every particle
    fast.set_state(moved)
    ref.set_state(moved)
    fast.run(solver, DT, 5)
    for _ in range(5):
        solver.step(ref, DT)
    assert contact.rebuilds == built
    assert (contact.overflowed() > 0) == (capacity == 1)
    assert np.array_equal(state(fast), state(ref)), np.abs(state(fast) - state(ref)).max()


@pytest.mark.parametrize("value", [0, -3, 2.5, "8"])
def test_a_bad_capacity_is_a_scene_error_naming_it(value):
    with pytest.raises(pd.SceneError, match="self_contact: capacity"):
        pd.Builder().self_contact(0.01, capacity=value)
