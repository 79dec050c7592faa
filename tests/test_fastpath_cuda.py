"""The fast path on a CUDA device against the reference path on the same device and the CPU.

Oracle: the Witkin loop (``solver.step``) on the same scene and device, and the CPU's fast path.
For each fused solver, on a cloth with every kind of force and a floor: the fast path
(``system.run``, eagerly and replaying graphs) agrees with the reference to float32 (float64)
rounding over the run, the graph replay gives the eager run's bits, and a blow-up inside a graph
replay names its step and keeps the last good state. Skipped where no CUDA device is present
(``pytest -m cuda`` runs only these and the other CUDA tests).
"""

from __future__ import annotations

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")]

STEPS = 256
DT = 2e-4
SOLVERS = ["symplectic-euler", "verlet", "euler", "midpoint", "rk4"]


# f = (-z, 0, x) 0.01 sin t   (a user field, compiled into the fused kernels)
@wp.func
def swirl(x: typing.Any, v: typing.Any, t: typing.Any):
    return type(x)(-x[2], type(x[0])(0.0), x[0]) * (type(x[0])(0.01) * wp.sin(t))


def scene(precision: str, device: str) -> pd.ParticleSystem:
    """A 12 x 12 cloth nailed at a corner and a 6-particle rope with angle springs, under every
    kind of force (gravity, drag, wind, attractor, vortex, a field) above a plane with friction."""
    b = pd.Builder()
    grid = b.add_cloth_grid(12, 12, 0.05, origin=(-0.3, 0.5, -0.3), mass=0.01, stiffness=200.0, damping=0.02)
    b.nail(grid[0, 0])
    rope = b.add_particles(np.array([[0.6 + 0.05 * k, 0.8, 0.0] for k in range(6)]), masses=0.01)
    b.add_springs(rope[:-1], rope[1:], 100.0, 0.01)
    b.add_angle_springs(rope[:-2], rope[1:-1], rope[2:], 0.01, 0.001)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.001))
    b.add_force(pd.Wind((0.5, 0.0, 0.2), 0.001))
    b.add_force(pd.Attractor((0.0, 1.0, 0.0), 1e-4))
    b.add_force(pd.Vortex((0.0, 0.0, 0.0), strength=1e-4))
    b.add_force(pd.Field(swirl))
    b.add_plane((0.0, 0.3, 0.0), (0.0, 1.0, 0.0), restitution=0.3, friction=0.4)
    return b.build(device=device, precision=precision)


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_cuda_fast_path_matches_the_reference_and_graphs_match_eager(precision, name):
    tol = 1e-4 if precision == "float32" else 1e-10
    ref, fast, eager, cpu = (scene(precision, d) for d in ("cuda:0", "cuda:0", "cuda:0", "cpu"))
    for s in (ref, fast, eager, cpu):
        s.check_stability = False
    solver = pd.make_solver(name)
    for _ in range(STEPS):
        solver.step(ref, DT)
    fast_solver = pd.make_solver(name)
    fast.run(fast_solver, DT, STEPS)
    stepper = eager.stepper(eager_solver := pd.make_solver(name), DT)
    stepper.graph_steps = 0  # every step launched eagerly
    eager.run(eager_solver, DT, STEPS)
    cpu.run(pd.make_solver(name), DT, STEPS)
    assert fast.stepper(fast_solver, DT).fused
    x_ref, x_fast, x_eager, x_cpu = (s.positions() for s in (ref, fast, eager, cpu))
    assert np.abs(x_fast - x_ref).max() <= tol, f"{name} {precision}: fast path against the reference"
    assert np.abs(x_fast - x_cpu).max() <= tol, f"{name} {precision}: CUDA against the CPU"
    np.testing.assert_array_equal(x_fast, x_eager, err_msg=f"{name} {precision}: graph replay against eager")
    assert fast.time == ref.time


def test_cuda_blow_up_inside_a_graph_keeps_the_last_good_state():
    # a stiff zero-length spring at a step far above its stability limit diverges within 640 steps
    b = pd.Builder()
    i = b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1, 0, 0), (0.0, 1.0, 0.0), 1e-3)
    b.nail(i)
    b.add_spring(i, 1, 1e6, rest_length=0.0)
    s = b.build(device="cuda:0")
    s.check_stability = False
    with pytest.raises(pd.InstabilityError) as blown:
        s.run(pd.SymplecticEuler(), 1e-2, 640)
    assert np.isfinite(s.positions()).all()
    assert s.step_count == blown.value.step - 1
