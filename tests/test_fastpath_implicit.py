"""ImplicitEuler's fast path (``system.run``: fused kernels, the CG loop on the device) against its
reference step (``solver.step``), bit for bit on the CPU, and against a dense NumPy backward-Euler solve.
The reference step itself is held to closed forms in tests/test_implicit.py."""

from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.scenes.stiff import stiff_cloth
from particledyn.solvers.cg import PCG
from particledyn.stepper import Stepper
from reference import dense_backward_euler, random_network, tight


# --- the fast path (system.run) against the reference step -------------------------------------------
# On the CPU the fused kernels do the reference's arithmetic in the same order: bit-equal. Not the same
# arithmetic, so equal to rounding propagated through the CG solves (within 1e-4 of the state's
# magnitude after 6 steps in float32 at tol 1e-5, 1e-9 in float64 at tol 1e-10):
# - on CUDA, where the compiler may contract a * b + c into an FMA differently in the fused and the
#   reference kernels;
# - with a force that has no fused terms (an external force): the fast path adds its force first, the
#   reference in force order.


@wp.func
def swirl(x: Any, v: Any, t: Any):
    return type(x)(-x[2], type(t)(0.3) * x[1], x[0]) * (type(t)(1.0) + t)


class ExternalDrag(pd.Drag):
    """Drag without fused terms: on the fast path its force is an external force (applied from the host)."""

    def fused_terms(self, system):
        return None


class OldStyleDrag(pd.Drag):
    """Drag with Jacobian products but no Jacobian terms: the implicit step stays on the reference path."""

    def jacobian_terms(self, system):
        return None


def network_scene():
    x, v, ends, ks, kd, rest, m, nailed = random_network()
    b = pd.Builder()
    b.add_particles(x, v, m)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.nail(np.flatnonzero(nailed))
    b.add_force(pd.Gravity())
    b.add_force(pd.Drag(0.3))
    b.add_force(pd.Wind((1.0, 0.0, 0.5), 0.2))
    b.add_force(pd.Field(swirl))       # no Jacobian: explicit
    return b


def external_scene():
    b = stiff_cloth(size=5)
    b.add_force(ExternalDrag(0.002))
    return b


def floor_scene():
    b = stiff_cloth(size=6)                      # swings down onto a floor: contact, bounces, friction
    b.add_plane((0.0, 0.9, 0.0), (0.0, 1.0, 0.0), restitution=0.3, friction=0.4)
    return b


SCENES = {"stiff-cloth": lambda: stiff_cloth(size=6), "network": network_scene, "external-force": external_scene,
          "floor": floor_scene}


def close_states(a, b, device, precision, same_arithmetic=True, envelope=0.0):
    """a == b bit for bit on the CPU where the arithmetic is the same, else to rounding: the bound above,
    or 4x ``envelope`` where larger (how far the scene's own reference run moves when its initial state is
    perturbed at the precision's rounding level: see ``rounding_envelope``)."""
    if device == "cpu" and same_arithmetic:
        np.testing.assert_array_equal(a, b)
    else:
        bound = 1e-4 if precision == "float32" else 1e-9
        np.testing.assert_allclose(a, b, rtol=0.0, atol=max(bound * max(np.abs(b).max(), 1.0), 4.0 * envelope))


def rounding_envelope(scene, device, precision, dt, steps, reference_state):
    """The largest state difference after ``steps`` reference steps between ``reference_state`` and a run
    from the same start perturbed by 2 eps relative (eps of ``precision``): what rounding alone does to
    this scene. Contact and friction amplify it (a particle that touches the floor one step earlier, a
    friction cone left at another iterate of a CG solve to tol 1e-5): measured on the CPU, the float32
    floor scene parts by ~7e-2 m/s in 20 steps from a 1e-7 perturbation, the stiff cloth alone by ~8e-5."""
    system = SCENES[scene]().build(device=device, precision=precision)
    y = system.get_state().numpy()
    eps = np.finfo(y.dtype).eps
    system.set_state(y * (1.0 + 2.0 * eps * np.sin(np.arange(y.size))))
    solver = solver_for(precision)
    for _ in range(steps):
        solver.step(system, dt)
    return float(np.abs(system.get_state().numpy() - reference_state).max())


def solver_for(precision, **options):
    return pd.ImplicitEuler(tol=1e-5 if precision == "float32" else 1e-10, **options)


@pytest.mark.parametrize("scene", list(SCENES))
def test_fused_step_matches_reference(device, precision, scene):
    dt, steps = 1.0 / 60.0, 6 if scene != "floor" else 20
    reference = SCENES[scene]().build(device=device, precision=precision)
    fused = SCENES[scene]().build(device=device, precision=precision)
    ref_solver, fused_solver = solver_for(precision), solver_for(precision)
    iterations = []
    for _ in range(steps):
        ref_solver.step(reference, dt)
        iterations.append(ref_solver.last_iterations)
    fused.run(fused_solver, dt, 2)
    fused.run(fused_solver, dt, steps - 2)
    stepper = fused.stepper(fused_solver, dt)
    assert stepper.fused, stepper.reason
    same = scene != "external-force"
    ref_state = reference.get_state().numpy()
    envelope = 0.0 if device == "cpu" and same else rounding_envelope(scene, device, precision, dt, steps, ref_state)
    close_states(fused.get_state().numpy(), ref_state, device, precision, same, envelope)
    assert (fused.time, fused.step_count) == (reference.time, reference.step_count)
    assert min(iterations) >= 1
    if device == "cpu" and same:   # the iteration counts are read back from the device
        assert fused_solver.total_iterations == ref_solver.total_iterations == sum(iterations)
        assert fused_solver.last_iterations == ref_solver.last_iterations
        assert fused_solver.last_residual == ref_solver.last_residual
    else:
        assert abs(fused_solver.total_iterations - sum(iterations)) <= steps
    assert 0.0 < fused_solver.last_residual <= fused_solver.tol
    if scene == "floor":   # the floor holds, where the cloth alone would have gone through it
        assert fused.positions()[:, 1].min() >= 0.9 - 1e-5
        alone = stiff_cloth(size=6).build(device=device, precision=precision)
        alone.run(solver_for(precision), dt, steps)
        assert alone.positions()[:, 1].min() < 0.88


def test_fused_runs_are_deterministic(device):
    runs = []
    for _ in range(2):
        system = stiff_cloth(size=6).build(device=device)
        solver = solver_for("float32")
        system.run(solver, 1 / 60, 5)
        runs.append((system.get_state().numpy(), solver.total_iterations))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


def test_fused_cg_matches_dense_solve(device, precision):
    x, v, ends, ks, kd, rest, m, nailed = random_network()
    k_drag, g, h = 0.3, np.array([0.0, -9.81, 0.0]), 0.05
    b = pd.Builder()
    b.add_particles(x, v, m)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.nail(np.flatnonzero(nailed))
    b.add_force(pd.Gravity(g))
    b.add_force(pd.Drag(k_drag))
    system = b.build(device=device, precision=precision)
    solver = pd.ImplicitEuler(tol=tight(precision))
    system.run(solver, h, 1)
    assert system.stepper(solver, h).fused
    x1, v1 = dense_backward_euler(x, v, ends, ks, kd, rest, m, nailed, k_drag, g, h)
    tol = 1e-9 if precision == "float64" else 2e-4
    np.testing.assert_allclose(system.velocities(), v1, rtol=tol, atol=tol * np.abs(v1).max())
    np.testing.assert_allclose(system.positions(), x1, rtol=tol, atol=tol)
    assert 1 <= solver.last_iterations <= 3 * (~nailed).sum()


def graph_stepper(system, solver, dt, graph_steps):
    """A stepper that replays graphs of ``graph_steps`` steps (0: none): CUDA graphs on a GPU, Warp's
    CPU graphs on the CPU, the CG loops as while nodes inside them."""
    return Stepper(system, solver, dt, graph_steps=graph_steps)


def first_rise(counts, after):
    """The first step k >= after whose iteration count exceeds every earlier step's."""
    return next(k for k in range(after, len(counts)) if counts[k] > max(counts[:k]))


@pytest.mark.parametrize("graph_steps", [0, 4])
def test_fused_non_convergence_keeps_the_last_good_state(device, graph_steps):
    dt = 1 / 60
    # the reference's iteration counts grow as the cloth swings: a max_iter below a later step's count
    # lets the first steps converge and stops the run at that step
    reference = stiff_cloth(size=6).build(device=device, precision="float64")
    solver = pd.ImplicitEuler(tol=1e-6)
    counts, states = [], [reference.get_state().numpy()]
    for _ in range(12):
        solver.step(reference, dt)
        counts.append(solver.last_iterations)
        states.append(reference.get_state().numpy())
    bad = first_rise(counts, 6)
    max_iter = counts[bad] - 1

    system = stiff_cloth(size=6).build(device=device, precision="float64")
    fused = pd.ImplicitEuler(tol=1e-6, max_iter=max_iter)
    stepper = graph_stepper(system, fused, dt, graph_steps)
    with pytest.raises(pd.ConvergenceError, match="did not converge") as info:
        stepper.run(12)
    assert stepper.fused and bool(stepper._graphs) == bool(graph_steps)
    e = info.value
    assert isinstance(e, pd.InstabilityError)
    assert e.step == system.step_count == bad and e.time == system.time == pytest.approx(bad * dt)
    assert e.iterations == max_iter == fused.last_iterations and e.residual > 1e-6
    assert 0 <= e.particle < system.particle_count
    close_states(system.get_state().numpy(), states[bad], device, "float64")   # the step was not taken
    # the reference raises the same error at the same step
    again = stiff_cloth(size=6).build(device=device, precision="float64")
    capped = pd.ImplicitEuler(tol=1e-6, max_iter=max_iter)
    for _ in range(bad):
        capped.step(again, dt)
    with pytest.raises(pd.ConvergenceError) as ref_info:
        capped.step(again, dt)
    r = ref_info.value
    assert (r.step, r.time, r.iterations) == (e.step, e.time, e.iterations)
    if device == "cpu":
        assert (r.particle, r.residual, str(r)) == (e.particle, e.residual, str(e))
        assert fused.total_iterations == capped.total_iterations
    # the system goes on from there with a solver that can
    system.run(pd.ImplicitEuler(tol=1e-6), dt, 2)
    close_states(system.get_state().numpy(), states[bad + 2], device, "float64")


def test_fused_graph_replay_matches_reference(device, precision):
    dt, steps = 1 / 60, 13   # one eager step, then three graphs of four steps
    reference = stiff_cloth(size=6).build(device=device, precision=precision)
    system = stiff_cloth(size=6).build(device=device, precision=precision)
    ref_solver, solver = solver_for(precision), solver_for(precision)
    for _ in range(steps):
        ref_solver.step(reference, dt)
    stepper = graph_stepper(system, solver, dt, 4)
    stepper.run(steps)
    assert stepper.fused and stepper._graphs   # the graphs did run
    close_states(system.get_state().numpy(), reference.get_state().numpy(), device, precision)
    assert (system.step_count, system.time) == (reference.step_count, reference.time)
    if device == "cpu":
        assert solver.total_iterations == ref_solver.total_iterations
        assert solver.last_iterations == ref_solver.last_iterations
    else:
        assert abs(solver.total_iterations - ref_solver.total_iterations) <= steps


def test_forces_without_jacobian_terms_stay_on_the_reference_path(device):
    def scene():
        b = stiff_cloth(size=5)
        b.add_force(OldStyleDrag(0.002))
        return b

    a, b = scene().build(device=device), scene().build(device=device)
    sa, sb = solver_for("float32"), solver_for("float32")
    for _ in range(3):
        sa.step(a, 1 / 60)
    b.run(sb, 1 / 60, 3)
    stepper = b.stepper(sb, 1 / 60)
    assert not stepper.fused and "no fused step" in stepper.reason
    np.testing.assert_array_equal(a.get_state().numpy(), b.get_state().numpy())
    assert sb.total_iterations == sa.total_iterations


# a slow study (~13 s of kernels no other test compiles: the CUDA variant of the PCG kernels built for the
# CPU's cooperative blocks); on a CUDA device this file's tests run that variant against the reference
@pytest.mark.slow
def test_the_cuda_reductions_run_on_cpu_blocks(monkeypatch):
    # The CUDA variant of the PCG kernels sums each block of 256 particles with a tile reduction; Warp's
    # cooperative CPU blocks run it here: fused and reference agree bit for bit, and the solve matches
    # the CPU variant's (one partial per particle) to rounding.
    from particledyn.kernels.solvers import cg as cg_kernels

    def run():
        out = []
        for path in ("reference", "fused"):
            system = stiff_cloth(size=23).build(precision="float64")  # 529 particles: two whole blocks and a part
            solver = pd.ImplicitEuler(tol=1e-11)
            if path == "reference":
                for _ in range(3):
                    solver.step(system, 1 / 60)
            else:
                system.run(solver, 1 / 60, 3)
            out.append((system.get_state().numpy(), solver.total_iterations, solver.last_residual))
        return out

    (cpu_ref, cpu_fused) = run()
    make = cg_kernels.pcg_kernels
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    monkeypatch.setattr(cg_kernels, "pcg_kernels", lambda precision, cpu: make(precision, False))
    (tile_ref, tile_fused) = run()
    np.testing.assert_array_equal(tile_fused[0], tile_ref[0])
    assert tile_fused[1:] == tile_ref[1:]
    assert tile_ref[2] != cpu_ref[2]   # another summation order: the tile path did run
    np.testing.assert_allclose(tile_ref[0], cpu_ref[0], rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("graph_steps", [0, 4])
def test_iterations_per_loop_pass_give_the_same_bits(device, graph_steps, monkeypatch):
    # The CG loop may run several iterations per pass of its while loop: the iterations past
    # convergence do nothing, so the state, the iteration counts and the residual are the same bits.
    results = []
    for per_pass in (1, 3):
        monkeypatch.setattr(PCG, "iterations_per_pass", per_pass)
        system = stiff_cloth(size=6).build(device=device)
        solver = pd.ImplicitEuler(tol=1e-6)
        stepper = graph_stepper(system, solver, 1 / 60, graph_steps)
        stepper.run(9)
        results.append((system.get_state().numpy(), solver.total_iterations, solver.last_iterations,
                        solver.last_residual))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    assert results[0][1:] == results[1][1:]
