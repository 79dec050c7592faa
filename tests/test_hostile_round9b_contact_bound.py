"""The stability estimate of self-contact in a scene without springs (a packed cloud of particles).
The bound counted k (1 + pi (h / s)^2) a particle, s the scene's shortest spring: with no spring it
counted one contact, where each particle of a 5 x 5 x 5 lattice 1.2 cm apart with h = 2 cm touches 18
others; ``max_stable_dt`` said 4.5 ms, and Verlet at 0.9 of it (no damping, no gravity: a conservative
system) more than doubled the energy in 0.2 s. Now a scene without springs counts each particle's
partners within h at its current positions (at least 1); with springs the layer estimate is kept."""

import math

import numpy as np
import pytest

import particledyn as pd

LATTICE = np.stack(np.meshgrid(*[np.arange(5)] * 3, indexing="ij"), -1).reshape(-1, 3) * 0.012


def pile():
    b = pd.Builder()
    b.add_particles(LATTICE, masses=0.01)
    b.self_contact(0.02, stiffness=1000.0)
    return b


def test_the_bound_counts_each_particles_partners_within_the_thickness():
    s = pile().build(precision="float64")
    d = np.linalg.norm(LATTICE[:, None] - LATTICE[None, :], axis=2)
    partners = ((d < 0.02) & (d > 0)).sum(axis=1)  # NumPy's all pairs
    omega = math.sqrt(np.max(2.0 * 1000.0 * partners / 0.01))
    assert partners.max() == 18
    assert s.omega_max() == pytest.approx(omega, rel=1e-12)


@pytest.mark.parametrize("solver", ["verlet", "symplectic-euler"])
def test_a_step_within_the_estimate_keeps_a_conservative_clouds_energy(solver):
    s = pile().build(precision="float64")
    dt = 0.9 * s.max_stable_dt(pd.make_solver(solver))
    e0 = s.energy()
    s.run(pd.make_solver(solver), dt, int(0.2 / dt))
    assert abs(s.energy() / e0 - 1.0) < 0.05


def test_a_cloth_keeps_the_layer_estimate():
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.01, mass=0.01, stiffness=0.0)
    b.self_contact(0.02, stiffness=1000.0)
    s = b.build(precision="float64")
    layer = 1.0 + math.pi * (0.02 / 0.01) ** 2
    assert s.omega_max() == pytest.approx(math.sqrt(2.0 * 1000.0 * layer / 0.01), rel=1e-12)
