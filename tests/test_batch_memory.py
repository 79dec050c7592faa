"""pd.Batch memory: a varied spring scale costs a row of the scene's parameter classes per world
(not a copy per spring), and a world of the batch costs about what the same world run alone keeps
(its stepper's state buffers, clocks, watchdog flag and accumulators): the oracle is that solo
system's own arrays."""

import numpy as np
import warp as wp

import particledyn as pd


def cloth(n: int) -> pd.Builder:
    b = pd.Builder()
    g = b.add_cloth_grid(n, n, 0.02, mass=0.01, stiffness=500.0, damping=0.05, bend_stiffness=50.0)
    b.nail(g[0, 0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


def shard_bytes(batch: pd.Batch) -> int:
    """Bytes of the batch's own arrays (state, clocks, watchdog, accumulators, varied rows)."""
    total = 0
    for s in batch.shards:
        arrays = [*s._x, *s._v, *s._clock, s.flag, s.acc, s.mass, s.inv_mass, s.x0, s.v0, s.h_world, s.dt_world,
                  s.fresh, *s._rows.values()]
        total += sum(a.capacity for a in arrays)
    return total


def test_a_varied_spring_scale_costs_a_row_of_classes_per_world():
    worlds = 8
    vary = {"stiffness_scale": np.linspace(0.5, 2.0, worlds), "damping_scale.bend": np.linspace(1.0, 2.0, worlds)}
    batch = pd.Batch(cloth(6), worlds, vary, device="cpu")
    shard = batch.shards[0]
    springs = shard._part("springs")[0]
    per_world = [a for a in shard._rows.values() if a.ndim == 2]
    assert per_world and all(a.shape == (worlds, springs.class_count) for a in per_world)
    assert springs.class_count < springs.spring_count // 10
    batch.run("symplectic-euler", 1e-4, 4)  # and it runs: world 7 as alone
    b, _ = batch.world_builder(7)
    s = b.build(device="cpu")
    s.run(pd.SymplecticEuler(), 1e-4, 4)
    np.testing.assert_array_equal(batch.positions(7), s.positions())


def test_a_world_costs_about_a_solo_world():
    worlds, n = 32, 12
    batch = pd.Batch(cloth(n), worlds, {"stiffness_scale": np.linspace(0.8, 1.2, worlds),
                                        "stiffness_scale.bend": np.linspace(0.5, 1.0, worlds)}, device="cpu")
    batch.run("symplectic-euler", 1e-4, 2)
    system = cloth(n).build(device="cpu")
    solver = pd.SymplecticEuler()
    system.run(solver, 1e-4, 2)
    st = system.stepper(solver, 1e-4)
    solo = sum(a.capacity for a in [*st._ys, *st._clocks, st.flag, st.acc, st.ext] if isinstance(a, wp.array))
    assert shard_bytes(batch) / worlds <= 1.1 * solo
