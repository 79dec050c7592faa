"""Self-contact's lists built from led positions (y = x + s (v - c), kernels.lead_decision) and the drift test:
against a NumPy all-pairs oracle at every evaluation of a moving cloth (no pair within h ever missing), the
lead's closed form at a build, and the rebuild period of steady shear motion (about twice the unled one's)."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.forces.contact import SelfContact, exclusion_lists
from particledyn.kernels.forces import contact as kernels

H, K, SPACING, DT = 0.04, 800.0, 0.05, 1e-3


def contact_of(system):
    return next(f for f in system.forces if isinstance(f, SelfContact))


def joined(system, contact):
    """[n, n] bool: the pairs the exclusions leave out (NumPy, from the springs' ends)."""
    n = system.particle_count
    pairs = np.concatenate([np.asarray(f.ends).reshape(-1, 2) for f in system.forces
                            if getattr(f, "ends", None) is not None])
    offsets, excl = exclusion_lists(pairs, n, contact.rings)
    out = np.zeros((n, n), dtype=bool)
    out[np.repeat(np.arange(n), np.diff(offsets)), excl] = True
    return out


def whipped_patches():
    """Patch A (6 x 6) nailed flat; patch B (6 x 6) above it, thrown across it spinning (velocities from
    0.9 to 3.2 m/s, 2.2 m/s apart): it lands, slides and folds, so pairs keep entering and leaving contact."""
    b = pd.Builder()
    a = b.add_cloth_grid(6, 6, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    top = b.add_cloth_grid(6, 6, SPACING, origin=(-0.1, 0.045, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.self_contact(H, stiffness=K, damping=0.05)
    system = b.build("cpu", "float32")
    x, v = system.positions(), system.velocities()
    top = top.reshape(-1)
    r = x[top] - x[top].mean(axis=0)
    v[top] = np.array([2.0, -0.3, 0.4]) + np.cross(np.array([0.0, 8.0, 3.0]), r)  # a spin about the patch's center
    system.set_state(np.concatenate([x, v]).astype(np.float32))
    return system


def test_no_pair_within_the_thickness_is_ever_missing_from_the_lists_of_a_moving_cloth():
    """Before each step's evaluation at x_n the lists are prepared for x_n (drift test, maybe a rebuild);
    after the step they are still those lists: every unjoined pair closer than h at x_n (a NumPy all-pairs
    search) must be in both particles' lists."""
    system = whipped_patches()
    contact = contact_of(system)
    solver = pd.SymplecticEuler()
    n = system.particle_count
    skip = joined(system, contact)
    np.fill_diagonal(skip, True)
    steps, in_contact, led, kept_moving = 300, 0, 0, 0
    for step in range(steps):
        x = system.positions().astype(np.float64)
        built = contact.rebuilds
        system.run(solver, DT, 1)
        assert contact.overflowed() == 0
        counts = contact._partner_count.numpy()
        lists = contact._partners.numpy().reshape(n, contact.capacity)
        listed = np.zeros((n, n), dtype=bool)
        rows = np.repeat(np.arange(n), counts)
        listed[rows, np.concatenate([lists[i, :counts[i]] for i in range(n)])] = True
        d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
        close = (d < H) & ~skip
        missing = np.argwhere(close & ~listed)
        assert missing.size == 0, f"step {step}: pairs within h missing from the lists: {missing[:5].tolist()}"
        in_contact += int(close.sum() > 0)
        if contact.rebuilds > built:
            led += int(contact._lead.numpy()[0] > 0.0)
        else:  # kept: some particle moved more than margin / 2 since the build
            kept_moving += int(np.linalg.norm(x - contact._x_ref.numpy(), axis=1).max() > 0.5 * contact.margin)
    assert in_contact > steps // 3  # the patches touch for most of the run: the lists matter
    assert contact.rebuilds > 10 and led > 5  # rebuilt often, mostly with a lead: the led lists are what is checked
    assert kept_moving > 20  # and kept through steps where the plain skin test would have rebuilt


def test_a_build_leads_the_positions_by_the_closed_form_and_lists_the_led_partners():
    """y = x + s (v - c), s = LEAD margin / |v_max - v_min| (per axis box), c the box's center; the lists are the
    brute-force partners within h + margin at y, and every unjoined pair within h at x is among them."""
    b = pd.Builder()
    b.add_cloth_grid(6, 6, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0)
    b.add_cloth_grid(6, 6, SPACING, origin=(0.01, 0.03, 0.02), mass=0.01, stiffness=200.0)
    b.self_contact(H, stiffness=K)
    system = b.build("cpu", "float32")
    contact = contact_of(system)
    rng = np.random.default_rng(5)
    n = system.particle_count
    x = system.positions()
    v = rng.uniform(-2.0, 3.0, size=(n, 3)).astype(np.float32)
    contact.rebuild(system, wp.array(x, dtype=wp.vec3, device="cpu"), wp.array(v, dtype=wp.vec3, device="cpu"))
    box = v.max(axis=0).astype(np.float64) - v.min(axis=0)
    s = kernels.LEAD * contact.margin / np.linalg.norm(box)
    c = 0.5 * (v.max(axis=0).astype(np.float64) + v.min(axis=0))
    y = contact._x_ref.numpy()
    np.testing.assert_allclose(contact._lead.numpy()[0], s, rtol=1e-6)
    np.testing.assert_allclose(y, x + s * (v - c), rtol=0, atol=1e-6)
    assert np.abs(y - x).max() > 0.2 * contact.margin  # a real lead, not a rounding
    skip = joined(system, contact)
    np.fill_diagonal(skip, True)
    counts = contact._partner_count.numpy()
    lists = contact._partners.numpy().reshape(n, contact.capacity)
    got = np.zeros((n, n), dtype=bool)
    got[np.repeat(np.arange(n), counts), np.concatenate([lists[i, :counts[i]] for i in range(n)])] = True
    y32 = y.astype(np.float32)
    want = (np.sum((y32[:, None, :] - y32[None, :, :]) ** 2, axis=2) < np.float32(contact.cell) ** 2) & ~skip
    assert np.array_equal(got, want)
    close = (np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2) < H) & ~skip
    assert close.sum() > 20 and not (close & ~got).any()


@pytest.mark.parametrize("gradient", [4.0, 6.5])
def test_steady_shear_rebuilds_at_the_period_of_its_closed_form(gradient):
    """Free particles (no forces but the contact, which none feels: rows 1.5 h apart) sliding in a shear flow
    v_x = G z: the displacements' spread after a build at time 0 from y = x + s (v - c) is G Z |t - s|, Z the
    rows' span, s = LEAD margin / (G Z), centered on 0: the lists hold while every displacement is within margin / 2
    of 0, to t = (LEAD + 1) margin / (G Z), about twice the unled lists' (their box's diagonal G Z t within the
    margin: to 0.9995 margin / (G Z))."""
    rows, per_row = 5, 6
    z = np.repeat(np.arange(rows) * 1.5 * H, per_row)
    x = np.stack([np.tile(np.arange(per_row) * 1.5 * H, rows), np.zeros_like(z), z], axis=1)
    v = np.stack([gradient * z, np.zeros_like(z), np.zeros_like(z)], axis=1)
    b = pd.Builder()
    b.add_particles(x, v, 0.01)
    b.self_contact(H, stiffness=K)
    system = b.build("cpu", "float32")
    contact = contact_of(system)
    solver = pd.SymplecticEuler()
    dt = 2e-3
    spread = gradient * z.max()  # G Z [m/s]
    period = (kernels.LEAD + 1.0) * contact.margin / (spread * dt)  # steps a list holds
    steps = 200
    system.run(solver, dt, 1)  # the first build (v spread: led)
    built = contact.rebuilds
    system.run(solver, dt, steps)
    got = contact.rebuilds - built
    want = steps // (int(np.floor(period)) + 1)
    assert abs(got - want) <= 1, (got, want, period)
    unled = steps // (int(np.floor(0.999 * contact.margin / (spread * dt))) + 1)
    assert got < 0.6 * unled  # (the lists built from x would rebuild about twice as often)


def test_a_non_finite_velocity_builds_from_the_positions_themselves():
    """A NaN or an infinite velocity (a blow-up the watchdog is about to name) leads nothing: s = 0, y = x."""
    b = pd.Builder()
    b.add_cloth_grid(4, 4, SPACING, mass=0.01, stiffness=200.0)
    b.self_contact(H, stiffness=K)
    system = b.build("cpu", "float32")
    contact = contact_of(system)
    x = system.positions()
    for bad in (np.nan, np.inf):
        v = np.ones_like(x)
        v[5, 1] = bad
        contact.rebuild(system, wp.array(x, dtype=wp.vec3, device="cpu"), wp.array(v, dtype=wp.vec3, device="cpu"))
        assert contact._lead.numpy()[0] == 0.0
        assert np.array_equal(contact._x_ref.numpy(), x)
