"""``pd.Batch(..., engine="ray")`` stepped by ``pd.RK45(rtol=..., atol=..., max_steps=...)`` or
``pd.DOP853(..., first_step=...)``: only implicit Euler's settings travelled to the actors, which made the
adaptive solvers by their names alone, at the default tolerances: other internal steps and other states
than the same batch in process, in silence (and a ``max_steps`` that froze a world in process did not
there). Now the adaptive solvers' settings travel too, and the actors give the in-process bits."""

import numpy as np
import pytest

import particledyn as pd

ray = pytest.importorskip("ray")

pytestmark = pytest.mark.slow  # (a Ray cluster's start-up)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, object_store_memory=80 * 1024 * 1024, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    yield
    ray.shutdown()


def scene() -> pd.Builder:
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=100.0, damping=0.01)
    b.nail(g[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("solver", [pd.RK45(rtol=1e-3, atol=1e-3, max_steps=3),
                                    pd.DOP853(rtol=1e-3, atol=1e-4, first_step=1e-5, max_steps=5)])
def test_the_adaptive_solvers_settings_reach_the_actors(local_ray, solver):
    vary = {"stiffness_scale": [1.0, 2.0, 50.0, 4.0]}
    here = pd.Batch(scene(), 4, vary)
    there = pd.Batch(scene(), 4, vary, devices=["cpu", "cpu"], engine="ray")
    for b in (here, there):
        b.run(solver, 1e-2, 4)
    np.testing.assert_array_equal(here.internal_steps(), there.internal_steps())
    np.testing.assert_array_equal(here.positions(), there.positions())
    np.testing.assert_array_equal(here.blown_up(), there.blown_up())
    assert [str(here.failure(w)) for w in range(4)] == [str(there.failure(w)) for w in range(4)]
