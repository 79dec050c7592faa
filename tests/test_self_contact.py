"""Cloth self-contact: two cloths dropped on each other stay a thickness apart; particles joined by a
spring feel no contact force; fast path equals the reference path; the force against NumPy."""

import numpy as np

import particledyn as pd

G = 9.81


def test_contact_force_matches_numpy_and_skips_spring_joined_pairs():
    rng = np.random.default_rng(2)
    x = rng.uniform(0.0, 0.1, size=(40, 3))
    h, k = 0.03, 500.0
    b = pd.Builder()
    b.add_particles(x, None, 0.01)
    joined = np.array([[0, 1], [2, 3], [4, 5], [1, 7]])
    b.add_springs(joined[:, 0], joined[:, 1], 0.0)  # zero-stiffness springs: only the exclusion
    b.self_contact(h, stiffness=k)
    system = b.build(precision="float64")
    f = system.deriv_eval().numpy().reshape(2, -1, 3)[1] * 0.01
    expect = np.zeros_like(x)
    skip = {tuple(p) for p in joined} | {tuple(p[::-1]) for p in joined}
    for i in range(len(x)):  # the oracle: all pairs
        for j in range(len(x)):
            r = x[i] - x[j]
            d = np.linalg.norm(r)
            if i != j and d < h and (i, j) not in skip:
                expect[i] += k * (h - d) * r / d
    np.testing.assert_allclose(f, expect, rtol=1e-10, atol=1e-12)
    assert np.abs(expect).max() > 0  # some pairs are in contact


def two_cloths(precision="float32"):
    b = pd.Builder()
    n, h = 6, 0.05
    b.add_cloth_grid(n, n, h, origin=(0.0, 0.02, 0.0), mass=0.002, stiffness=50.0, damping=0.01)
    b.add_cloth_grid(n, n, h, origin=(0.01, 0.2, 0.012), mass=0.002, stiffness=50.0, damping=0.01)
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    b.add_plane((0, 0, 0), (0, 1, 0), restitution=0.0, friction=0.5)
    b.self_contact(0.02, stiffness=200.0)
    return b.build(precision=precision), n * n


def test_two_cloths_dropped_on_each_other_stay_a_thickness_apart():
    system, half = two_cloths()
    solver = pd.SymplecticEuler()
    closest = []
    for _ in range(10):
        system.run(solver, 5e-4, 100)
        x = system.positions()
        d = np.linalg.norm(x[:half, None] - x[None, half:], axis=2)
        closest.append(d.min())
    assert x[half:, 1].mean() < 0.05  # the top cloth came down onto the bottom one
    # apart by the thickness, less the penalty's give under the cloth's weight (m g / k ~ 1e-4 m)
    assert min(closest) > 0.02 * 0.9


def test_self_contact_fast_path_equals_reference():
    fast, _ = two_cloths("float64")
    reference, _ = two_cloths("float64")
    assert fast.stepper(pd.SymplecticEuler(), 5e-4).fused
    fast.run(pd.SymplecticEuler(), 5e-4, 200)
    step = pd.SymplecticEuler()
    for _ in range(200):
        step.step(reference, 5e-4)
    np.testing.assert_array_equal(fast.positions(), reference.positions())
