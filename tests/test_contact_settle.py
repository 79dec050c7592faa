"""Self-contact's rebuild rule, its last stage: displacements since the build that spread over a box of
diagonal above the margin but lie within margin / 2 of the box's center keep the lists (no two differ by
more than the margin: a NumPy check of every pair), and the forces stay the reference's bit for bit;
one displacement past margin / 2 of the center rebuilds them."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.forces.contact import SelfContact

H, K, SPACING, DT = 0.04, 800.0, 0.05, 1e-3


def patches(capacity=24):
    """Patch A (16 particles) nailed flat at y = 0; patch B above it (offset by half a cell), lying on it."""
    b = pd.Builder()
    a = b.add_cloth_grid(4, 4, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    b.add_cloth_grid(4, 4, SPACING, origin=(0.02, 0.035, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.self_contact(H, stiffness=K, damping=0.05, capacity=capacity)
    return b.build("cpu", "float32")


def contact_of(system):
    return next(f for f in system.forces if isinstance(f, SelfContact))


def state(system):
    return np.concatenate([system.positions(), system.velocities()])


def crossed(x, margin, arm):
    """Patch B moved by 0.3 margin along x, four of its particles a further +-arm margins along x and y: the
    displacements' box is (0.84 + ...) margins wide along x and y, its center the common shift."""
    d = np.zeros_like(x)
    d[16:, 0] = 0.3 * margin
    for particle, axis, sign in ((17, 0, 1.0), (18, 0, -1.0), (21, 1, 1.0), (22, 1, -1.0)):
        d[particle, axis] += sign * arm * margin
    return d


@pytest.mark.parametrize("capacity", [24, 1])
def test_displacements_within_half_the_margin_of_their_center_keep_the_lists(capacity):
    solver = pd.SymplecticEuler()
    fast, ref = patches(capacity), patches(capacity)
    fast.run(solver, DT, 1)
    solver.step(ref, DT)
    contact = contact_of(fast)
    built = contact.rebuilds
    x = fast.positions()
    d = crossed(x, contact.margin, 0.42)
    assert np.sqrt(np.sum((d.max(0) - d.min(0)) ** 2)) > 1.1 * contact.margin  # the box alone would rebuild
    assert np.linalg.norm(d, axis=1).max() > 0.5 * contact.margin  # so would the drift check
    pairwise = np.linalg.norm(d[:, None, :] - d[None, :, :], axis=2).max()
    assert pairwise <= contact.margin  # the oracle: no pair's distance changed by more than the margin
    moved = np.concatenate([x + d, np.zeros_like(x)])
    fast.set_state(moved)
    ref.set_state(moved)
    assert contact.rebuilds == built
    for _ in range(3):
        fast.run(solver, DT, 1)
        solver.step(ref, DT)
        assert contact.rebuilds == built  # the ball about the box's center holds
    assert (contact.overflowed() > 0) == (capacity == 1)
    got = ref.forces[-1]
    assert got.potential_energy(ref, ref.x) > 0.0  # the patches are in contact: the forces are not all zero
    assert np.array_equal(state(fast), state(ref)), np.abs(state(fast) - state(ref)).max()


def test_a_displacement_past_half_the_margin_from_the_center_rebuilds():
    solver = pd.SymplecticEuler()
    fast = patches()
    fast.run(solver, DT, 1)
    contact = contact_of(fast)
    built = contact.rebuilds
    x = fast.positions()
    moved = np.concatenate([x + crossed(x, contact.margin, 0.52), np.zeros_like(x)])
    fast.set_state(moved)
    fast.run(solver, DT, 1)
    assert contact.rebuilds == built + 1
