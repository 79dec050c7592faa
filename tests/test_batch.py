"""pd.Batch: world i of a batch against the same scene run alone (the oracle), bit for bit; the
per-world watchdog, reset, in-place parameters, sharding and bad input."""

import os
from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd

from conftest import test_devices

W = 3
SOLVERS = ["symplectic-euler", "verlet", "euler", "midpoint", "rk4"]
DEVICE = test_devices()[-1]


def cloth(plane: bool = True, drag: bool = True) -> pd.Builder:
    b = pd.Builder()
    g = b.add_cloth_grid(4, 3, 0.1, mass=0.01, stiffness=200.0, damping=0.05, bend_stiffness=50.0)
    b.nail(g[0, 0])
    b.nail(g[0, -1])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    if drag:
        b.add_force(pd.Drag(0.01))
    if plane:
        b.add_plane((0.0, -0.15, 0.0), (0.0, 1.0, 0.0), restitution=0.5, friction=0.2)
    return b


def materials(worlds: int = W) -> dict:
    """Every varied parameter but the state and dt, different in each world."""
    return {
        "stiffness_scale": np.linspace(0.5, 2.0, worlds),
        "stiffness_scale.bend": np.linspace(1.0, 3.0, worlds),
        "damping_scale": np.linspace(1.0, 0.5, worlds),
        "mass_scale": np.linspace(1.0, 1.5, worlds),
        "gravity": np.stack([np.linspace(0.0, 1.0, worlds), np.linspace(-5.0, -15.0, worlds), np.zeros(worlds)], 1),
        "drag": np.linspace(0.0, 0.02, worlds),
        "restitution": np.linspace(0.0, 1.0, worlds),
        "friction": np.linspace(0.4, 0.0, worlds),
    }


def solo(batch: pd.Batch, i: int, solver: str, dt: float | None, runs, precision="float32", device=None):
    """World i built and run alone, run by run (the same solver object, as one loop would), on ``device``
    (default: this file's device; a test whose batch is elsewhere names the batch's)."""
    b, world_dt = batch.world_builder(i)
    s = b.build(device=device or DEVICE, precision=precision)
    s.check_stability = False
    method = pd.make_solver(solver)
    for steps in runs:
        s.run(method, dt if dt is not None else world_dt, steps)
    return s


@pytest.fixture(scope="module", params=["float32", "float64"])
def batch(request):
    return pd.Batch(cloth(), W, materials(), device=DEVICE, precision=request.param), request.param


@pytest.mark.parametrize("solver", SOLVERS)
def test_world_equals_solo_run(batch, solver):
    batch, precision = batch
    batch.reset(np.ones(W, dtype=bool))
    batch.run(solver, 2e-3, 70)  # a 64-step graph, then single steps
    batch.run(solver, 2e-3, 25)
    assert batch.blown_up().size == 0
    assert (batch.step_counts() == 95).all()
    for i in range(W):
        s = solo(batch, i, solver, 2e-3, (70, 25), precision)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
        assert batch.times()[i] == s.time
    # the worlds differ from each other (each parameter reached its world)
    assert not np.array_equal(batch.positions(0), batch.positions(1))


def test_energies_match_the_solo_systems(batch):
    batch, precision = batch
    batch.reset(np.ones(W, dtype=bool))
    batch.run("symplectic-euler", 2e-3, 30)
    e = batch.energies()
    for i in range(W):
        s = solo(batch, i, "symplectic-euler", 2e-3, (30,), precision)
        assert e["total"][i] == pytest.approx(s.energy(), rel=1e-5, abs=1e-9)
        assert e["kinetic"][i] == pytest.approx(s.kinetic_energy(), rel=1e-5, abs=1e-12)
        springs = next(f for f in s.forces if isinstance(f, pd.Springs))
        strain = np.abs(springs.strain(s.positions().astype(np.float64))).max()
        assert batch.max_strain()[i] == pytest.approx(strain, rel=1e-4)
        assert batch.max_speed()[i] == pytest.approx(np.linalg.norm(s.velocities(), axis=1).max(), rel=1e-6)
    np.testing.assert_allclose(e["total"], e["kinetic"] + e["gravity"] + e["springs"])


def test_a_varied_parameter_changes_only_its_world():
    m = materials()
    for key, values in m.items():  # every world the same (world 0's values) ...
        m[key] = np.repeat(values[:1], W, axis=0)
    m["stiffness_scale"] = np.array([1.0, 3.0, 1.0])  # ... but world 1's stiffness
    b = pd.Batch(cloth(), W, m, device=DEVICE)
    b.run("symplectic-euler", 2e-3, 40)
    np.testing.assert_array_equal(b.positions(0), b.positions(2))
    assert not np.array_equal(b.positions(0), b.positions(1))
    s = solo(b, 1, "symplectic-euler", 2e-3, (40,))
    np.testing.assert_array_equal(b.positions(1), s.positions())


def test_set_updates_parameters_in_place():
    b = pd.Batch(cloth(), W, materials(), device=DEVICE)
    b.run("symplectic-euler", 2e-3, 10)
    new = materials()
    new["mass_scale"] = np.array([2.0, 0.5, 1.0])
    new["stiffness_scale"] = np.array([3.0, 1.0, 0.25])
    b.set("mass_scale", new["mass_scale"])
    b.set("stiffness_scale", new["stiffness_scale"])
    b.reset(np.ones(W, dtype=bool))
    b.run("symplectic-euler", 2e-3, 30)
    fresh = pd.Batch(cloth(), W, new, device=DEVICE)
    fresh.run("symplectic-euler", 2e-3, 30)
    np.testing.assert_array_equal(b.positions(), fresh.positions())
    s = solo(fresh, 1, "symplectic-euler", 2e-3, (30,))
    np.testing.assert_array_equal(b.positions(1), s.positions())
    with pytest.raises(pd.SceneError, match="'dt'"):
        b.set("dt", np.full(W, 1e-3))


def test_sharding_over_two_cpu_shards_gives_the_same_bits():
    one = pd.Batch(cloth(), 5, materials(5), device="cpu")
    two = pd.Batch(cloth(), 5, materials(5), devices=["cpu", "cpu"])
    assert len(two.shards) == 2 and two.world_count == 5
    for b in (one, two):
        b.run("verlet", 2e-3, 30)
    np.testing.assert_array_equal(one.positions(), two.positions())
    np.testing.assert_array_equal(one.velocities(), two.velocities())
    np.testing.assert_array_equal(one.step_counts(), two.step_counts())


# --- per-world life ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unstable():
    """World 1's dt is far beyond symplectic Euler's limit; worlds 0 and 2 start moving."""
    b = cloth(plane=False, drag=False)
    v0 = np.zeros((W, b.particle_count, 3))
    v0[0, :, 1], v0[2, :, 0] = 0.5, -0.3
    return b, {"dt": np.array([1e-3, 0.05, 2e-3]), "v0": v0}


def test_a_world_that_blows_up_is_frozen_and_reported(unstable):
    builder, vary = unstable
    batch = pd.Batch(builder, W, vary, device=DEVICE)
    batch.run("symplectic-euler", None, 150)
    np.testing.assert_array_equal(batch.blown_up(), [1])
    assert np.isfinite(batch.positions()).all() and np.isfinite(batch.velocities()).all()
    for i in (0, 2):  # the neighbours went on, untouched
        s = solo(batch, i, "symplectic-euler", None, (150,))
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        assert batch.step_counts()[i] == 150
    # world 1 holds the state the solo watchdog leaves, with the same report
    b1, dt1 = batch.world_builder(1)
    s = b1.build(device=DEVICE)
    s.check_stability = False
    with pytest.raises(pd.InstabilityError) as solo_error:
        s.run(pd.SymplecticEuler(), dt1, 150)
    np.testing.assert_array_equal(batch.positions(1), s.positions())
    np.testing.assert_array_equal(batch.velocities(1), s.velocities())
    assert batch.step_counts()[1] == s.step_count
    err = batch.failure(1)
    assert isinstance(err, pd.InstabilityError) and "world 1" in str(err)
    assert (err.step, err.time, err.particle) == (solo_error.value.step, solo_error.value.time,
                                                  solo_error.value.particle)
    assert batch.failure(0) is None
    # a frozen world stays frozen on the next run; the others go on
    before = batch.positions(1)
    batch.run("symplectic-euler", None, 10)
    np.testing.assert_array_equal(batch.positions(1), before)
    assert list(batch.step_counts()[[0, 2]]) == [160, 160]


def test_reset_by_mask_restores_exactly_those_worlds(unstable):
    builder, vary = unstable
    batch = pd.Batch(builder, W, vary, device=DEVICE)
    x0, v0 = batch.positions(), batch.velocities()
    np.testing.assert_array_equal(v0, np.where(builder.build()._nailed[None, :, None], 0.0, vary["v0"]).astype(np.float32))
    batch.run("symplectic-euler", None, 100)
    assert list(batch.blown_up()) == [1]
    x, v = batch.positions(), batch.velocities()
    batch.reset(np.array([False, True, True]))
    np.testing.assert_array_equal(batch.positions()[1:], x0[1:])
    np.testing.assert_array_equal(batch.velocities()[1:], v0[1:])
    np.testing.assert_array_equal(batch.positions(0), x[0])
    np.testing.assert_array_equal(batch.velocities(0), v[0])
    assert list(batch.step_counts()) == [100, 0, 0] and batch.blown_up().size == 0
    batch.set("dt", np.array([1e-3, 1e-3, 2e-3]))
    batch.run("symplectic-euler", None, 20)
    s = solo(batch, 1, "symplectic-euler", None, (20,))
    np.testing.assert_array_equal(batch.positions(1), s.positions())
    batch.reset([0])  # indices work too
    np.testing.assert_array_equal(batch.positions(0), x0[0])


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize("worlds, vary, match", [
    (0, None, "worlds must be an integer >= 1, got 0"),
    (2.5, None, "worlds"),
    (3, {"stiffness_scale": [1.0, -0.5, 2.0]}, r"'stiffness_scale': world 1 has -0.5"),
    (3, {"gravity": np.zeros((2, 3))}, r"'gravity' has shape \(2, 3\); 3 worlds need shape \(3, 3\)"),
    (3, {"x0": np.zeros((3, 5, 3))}, r"'x0' has shape \(3, 5, 3\)"),
    (3, {"dt": [1e-3, 0.0, 1e-3]}, r"'dt': world 1 has 0.0"),
    (3, {"restitution": [0.5, 1.5, 0.0]}, r"'restitution': world 1 has 1.5"),
    (3, {"mass_scale": [1.0, 1.0, float("nan")]}, r"'mass_scale': world 2"),
    (3, {"stiffnes_scale": [1.0, 1.0, 1.0]}, "unknown parameter 'stiffnes_scale'"),
    (3, {"stiffness_scale.hem": [1.0, 1.0, 1.0]}, "no spring family 'hem'"),
    (3, {"drag.bend": [1.0, 1.0, 1.0]}, "only stiffness_scale and damping_scale"),
])
def test_bad_input_is_a_scene_error_naming_the_item(worlds, vary, match):
    with pytest.raises(pd.SceneError, match=match):
        pd.Batch(cloth(), worlds, vary)


def test_varying_a_force_the_scene_lacks_is_refused():
    with pytest.raises(pd.SceneError, match="vary 'drag': the scene has no Drag force"):
        pd.Batch(cloth(drag=False), 2, {"drag": [0.1, 0.2]})
    with pytest.raises(pd.SceneError, match="vary 'friction': the scene has no planes"):
        pd.Batch(cloth(plane=False), 2, {"friction": [0.1, 0.2]})


def test_run_and_reset_arguments_are_checked():
    b = pd.Batch(cloth(plane=False, drag=False), 2)
    with pytest.raises(pd.SceneError, match="does not vary 'dt'"):
        b.run("symplectic-euler", None, 1)
    with pytest.raises(pd.SceneError, match="bdf2"):
        b.run("bdf2", 1e-3, 1)
    with pytest.raises(pd.SceneError, match=r"shape \(2,\)"):
        b.reset(np.ones(3, dtype=bool))
    with pytest.raises(pd.SceneError, match="world 2 out of range"):
        b.positions(2)


@pytest.mark.parametrize("solver", ["symplectic-euler", "rk4", "euler"])
def test_per_world_stability_estimates_follow_the_parameters(solver):
    b = pd.Batch(cloth(), W, materials(), device=DEVICE)
    got = b.max_stable_dt(solver)
    for i in range(W):
        s = b.world_builder(i)[0].build(precision="float64")
        assert got[i] == pytest.approx(s.max_stable_dt(pd.make_solver(solver)), rel=1e-12)
    stiff = materials()
    stiff["stiffness_scale"] = stiff["stiffness_scale"] * 4.0
    b.set("stiffness_scale", stiff["stiffness_scale"])
    after = b.max_stable_dt(solver)
    for i in range(W):
        s = b.world_builder(i)[0].build(precision="float64")
        assert after[i] == pytest.approx(s.max_stable_dt(pd.make_solver(solver)), rel=1e-12)


def test_other_forces_run_in_every_world_with_the_template_values():
    """Angle springs, wind, an attractor, a zero-rest-length spring and an infinite-mass anchor ride
    along unvaried: each world still equals its solo run."""
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, mass=0.02, stiffness=150.0, damping=0.05)
    b.nail(g[0, 0])
    anchor = b.add_particle((0.0, 0.3, 0.3), mass=float("inf"))
    b.nail(anchor)
    b.add_spring(anchor, g[2, 2], 40.0, 0.05, rest_length=0.0)
    b.add_angle_springs([g[1, 0]], [g[1, 1]], [g[1, 2]], 0.02, 0.001)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Wind((1.0, 0.0, 0.5), 0.005))
    b.add_force(pd.Attractor((0.1, 0.5, 0.2), 0.002, 0.1))
    batch = pd.Batch(b, 2, {"stiffness_scale": [1.0, 2.5], "mass_scale": [1.0, 0.5]}, device=DEVICE)
    batch.run("symplectic-euler", 1e-3, 30)
    for i in range(2):
        s = solo(batch, i, "symplectic-euler", 1e-3, (30,))
        np.testing.assert_array_equal(batch.positions(i), s.positions())


def test_a_force_without_fast_path_terms_is_refused():
    class Push(pd.Force):
        name = "push"

        def apply(self, system, x, v, t, f_out):
            pass

    b = cloth(plane=False, drag=False)
    b.add_force(Push())
    with pytest.raises(pd.SceneError, match="'push' has no fast-path terms"):
        pd.Batch(b, 2)


@pytest.mark.parametrize("solver", ["rk45", "dop853"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_adaptive_worlds_take_their_own_steps_as_alone(precision, solver):
    """RK45 and DOP853 with a step size per world: each world's first step, internal steps,
    rejections and state are the solo solver's, though the worlds take different numbers of
    internal steps."""
    b = cloth(plane=False)
    vary = {"stiffness_scale": np.array([0.5, 2.0, 8.0]), "dt": np.array([2e-3, 5e-3, 1e-2])}
    batch = pd.Batch(b, W, vary, device=DEVICE, precision=precision)
    batch.run(solver, None, 6)
    batch.run(solver, None, 4)
    counts = batch.internal_steps()
    name = solver
    for i in range(W):
        world, dt = batch.world_builder(i)
        s = world.build(device=DEVICE, precision=precision)
        solver = pd.make_solver(name)
        s.run(solver, dt, 6)
        s.run(solver, dt, 4)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
        assert batch.times()[i] == s.time and batch.step_counts()[i] == 10
        assert list(counts[i]) == [solver.accepted_steps, solver.rejected_steps]
    assert len(set(counts[:, 0])) > 1  # the worlds' own counts
    batch.reset([1])
    assert list(batch.internal_steps()[1]) == [0, 0]
    with pytest.raises(pd.SceneError, match="without colliders"):
        pd.Batch(cloth(), 2, device=DEVICE).run(name, 1e-3, 1)


def typed_for(kernel, precision):
    """A generic batch kernel's copy for a precision's arrays (its launch's: vec3 for the state and
    gravity rows, the scalar for the rest) as ``typed_launch`` makes it, with that overload added."""
    from particledyn.kernels.modules import typed

    vector = {"x0", "v0", "x_out", "v_out", "x_src", "v_src", "g", "x", "v"}
    types = []
    for a in kernel.adj.args:
        if getattr(a.type, "dtype", None) is Any:
            dtype = precision.vec3 if a.label in vector else precision.scalar
            types.append(wp.array(dtype=dtype, ndim=a.type.ndim))
        else:
            types.append(a.type)
    k = typed(kernel, types)
    k.add_overload(types)
    return k


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"), reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_every_batched_kernel_compiles_for_sm90(precision, monkeypatch, tmp_path):
    """The GPU's batched kernels (ELL spring walks, varied rows, per-world mass and dt) compile
    with NVRTC (the oracle), before any is launched."""
    from particledyn import batch as batch_module
    from particledyn.kernels import batch as bk
    from particledyn.kernels.solvers.embedded import Method
    from particledyn.solvers.dop853 import pattern

    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    shard = batch_module.Shard(cloth(), batch_module.parse_vary(materials(2), 2, cloth()), 2, precision=precision)
    ev = bk.BatchEvaluation(shard.comp, shard.precision, cpu=False, vary_mass=True, vary_dt=True)
    kernels = [bk.make_symplectic_euler_step(ev, bk.SYMPLECTIC_MAX_REGISTERS), *bk.make_verlet_steps(ev),
               bk.make_rk_stage(ev),
               *bk.make_embedded_kernels(ev, Method(6))[:4], *bk.make_embedded_kernels(ev, Method(12, pattern()))[:4],
               *(typed_for(k, shard.precision) for k in (bk.reset_worlds, bk.take_rows, bk.world_diagnostics))]
    failures = []
    for k in kernels:
        try:
            wp.compile_aot_module(k.module, arch=90, module_dir=tmp_path / k.key, use_ptx=True)
        except Exception as e:  # noqa: BLE001 (every kernel's error is reported)
            failures.append(f"{k.key}: {type(e).__name__}: {e}")
    assert not failures, "\n".join(failures)
