"""Shards in Ray actors: the same bits as the batch in process (a local two-CPU Ray cluster)."""

import numpy as np
import pytest

import particledyn as pd
from hostile import small_cloth

ray = pytest.importorskip("ray")

# a Ray cluster's start-up is most of these tests' time: in the slow run, which installs the ray extra
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, object_store_memory=80 * 1024 * 1024, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    yield
    ray.shutdown()


def scene() -> pd.Builder:
    b = pd.Builder()
    g = b.add_cloth_grid(4, 3, 0.1, mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(g[0, 0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


def test_two_ray_actors_give_the_in_process_bits(local_ray):
    worlds = 8
    dt = np.full(worlds, 2e-3)
    dt[5] = 0.08  # this world blows up, in its actor
    vary = {"stiffness_scale": np.geomspace(0.5, 2.0, worlds), "dt": dt}
    here = pd.Batch(scene(), worlds, vary)
    there = pd.Batch(scene(), worlds, vary, devices=["cpu", "cpu"], engine="ray")
    for b in (here, there):
        b.run("symplectic-euler", None, 60)
        b.run("symplectic-euler", None, 20)
    np.testing.assert_array_equal(here.positions(), there.positions())
    np.testing.assert_array_equal(here.velocities(), there.velocities())
    np.testing.assert_array_equal(here.step_counts(), there.step_counts())
    np.testing.assert_array_equal(there.blown_up(), [5])
    assert str(there.failure(5)) == str(here.failure(5))
    assert there.failure(5).step == here.failure(5).step
    np.testing.assert_allclose(there.energies()["total"], here.energies()["total"], rtol=0, atol=0)
    there.reset([5])
    here.reset([5])
    np.testing.assert_array_equal(here.positions(), there.positions())
    assert there.blown_up().size == 0


def test_implicit_worlds_in_ray_actors_give_the_in_process_bits(local_ray):
    worlds = 4
    vary = {"stiffness_scale": np.geomspace(0.5, 4.0, worlds)}
    solver = pd.ImplicitEuler(tol=1e-5, max_iter=40)  # (its settings travel to the actors)
    here = pd.Batch(scene(), worlds, vary)
    there = pd.Batch(scene(), worlds, vary, devices=["cpu", "cpu"], engine="ray")
    for b in (here, there):
        b.run(solver, 5e-3, 12)
    np.testing.assert_array_equal(here.positions(), there.positions())
    np.testing.assert_array_equal(here.iterations(), there.iterations())
    assert here.iterations().min() > 0


# ``pd.Batch(..., engine="ray")`` stepped by ``pd.RK45(rtol=..., atol=..., max_steps=...)`` or ``pd.DOP853(...,
# first_step=...)``: only implicit Euler's settings travelled to the actors, which made the adaptive solvers by
# their names alone, at the default tolerances: other internal steps and other states than the same batch in
# process, in silence (and a ``max_steps`` that froze a world in process did not there). Now the adaptive
# solvers' settings travel too, and the actors give the in-process bits.
@pytest.mark.parametrize("solver", [pd.RK45(rtol=1e-3, atol=1e-3, max_steps=3),
                                    pd.DOP853(rtol=1e-3, atol=1e-4, first_step=1e-5, max_steps=5)])
def test_the_adaptive_solvers_settings_reach_the_actors(local_ray, solver):
    vary = {"stiffness_scale": [1.0, 2.0, 50.0, 4.0]}
    here = pd.Batch(small_cloth(), 4, vary)
    there = pd.Batch(small_cloth(), 4, vary, devices=["cpu", "cpu"], engine="ray")
    for b in (here, there):
        b.run(solver, 1e-2, 4)
    np.testing.assert_array_equal(here.internal_steps(), there.internal_steps())
    np.testing.assert_array_equal(here.positions(), there.positions())
    np.testing.assert_array_equal(here.blown_up(), there.blown_up())
    assert [str(here.failure(w)) for w in range(4)] == [str(there.failure(w)) for w in range(4)]
