"""Self-contact's cell table (the fast path's search): rows of cells hashed over a table of 2^b entries,
each row one or two contiguous ranges of the particles sorted by cell. With a table far smaller than
the particles' cells (every entry shared by several rows, rows wrapping past the table's end), the
lists are still the brute-force sets (each candidate taken once, through its own row) and the
overflow walk keeps the reference's bits."""

import numpy as np
import pytest

import particledyn as pd
from particledyn.forces import contact as contact_module
from particledyn.forces.contact import SelfContact, exclusion_lists

H, SPACING, DT = 0.04, 0.05, 1e-3


def crumpled(capacity=24):
    """A 6 x 6 patch nailed flat and a 6 x 6 patch falling on it, twisted, so its particles sit in many rows."""
    b = pd.Builder()
    a = b.add_cloth_grid(6, 6, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    b.add_cloth_grid(6, 6, SPACING, origin=(0.02, 0.06, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.self_contact(H, stiffness=800.0, damping=0.05, capacity=capacity)
    return b


@pytest.fixture
def tiny_table(monkeypatch):
    """A table of 16 entries for 72 particles: most entries hold several rows."""
    monkeypatch.setattr(contact_module, "_CELLS_PER_PARTICLE", 0)
    monkeypatch.setattr(contact_module, "_MIN_CELLS", 16)


def contact_of(system):
    return next(f for f in system.forces if isinstance(f, SelfContact))


def brute_force_lists(system, contact, x):
    n = x.shape[0]
    pairs = np.concatenate([np.asarray(f.ends).reshape(-1, 2) for f in system.forces
                            if getattr(f, "ends", None) is not None])
    offsets, excl = exclusion_lists(pairs, n, contact.rings)
    near = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2) < np.float32(contact.cell) ** 2
    np.fill_diagonal(near, False)
    rows = np.repeat(np.arange(n), np.diff(offsets))
    near[rows, excl] = False
    return near


def test_a_tiny_table_gives_the_brute_force_lists(tiny_table):
    system = crumpled().build("cpu", "float32")
    contact = contact_of(system)
    assert contact._mask + 1 == 16
    rng = np.random.default_rng(3)
    x0 = system.positions()
    n = x0.shape[0]
    # particles scattered over many rows (every row hashed onto one of 16 entries), some clustered
    x = (x0 + rng.uniform(-0.06, 0.06, size=x0.shape)).astype(np.float32)
    x[n // 2:] = x[:n // 2][rng.permutation(n // 2)] + rng.uniform(-0.03, 0.03, size=(n // 2, 3)).astype(np.float32)
    contact.rebuild(system, pd_array(x))
    counts = contact._partner_count.numpy()
    lists = contact._partners.numpy().reshape(n, contact.capacity)
    want = brute_force_lists(system, contact, x.astype(np.float32))
    assert (counts >= 0).all()
    got = np.zeros_like(want)
    for i in range(n):  # a test-side check of 72 lists
        row = lists[i, :counts[i]]
        assert len(set(row.tolist())) == counts[i], i  # no candidate twice
        got[i, row] = True
    assert np.array_equal(got, want)
    assert want.sum() > 50  # the scene has partners to find


def pd_array(x):
    import warp as wp
    return wp.array(x, dtype=wp.vec3, device="cpu")


@pytest.mark.parametrize("capacity", [24, 1])
def test_a_tiny_table_keeps_the_reference_bits(tiny_table, capacity):
    solver = pd.SymplecticEuler()
    fast = crumpled(capacity).build("cpu", "float32")
    ref = crumpled(capacity).build("cpu", "float32")
    fast.run(solver, DT, 150)
    for _ in range(150):
        solver.step(ref, DT)
    contact = contact_of(fast)
    assert (contact.overflowed() > 0) == (capacity == 1)
    assert contact.rebuilds > 1
    s_fast = np.concatenate([fast.positions(), fast.velocities()])
    s_ref = np.concatenate([ref.positions(), ref.velocities()])
    assert np.array_equal(s_fast, s_ref), np.abs(s_fast - s_ref).max()
