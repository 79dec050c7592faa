"""The CPU fast path's spring scatter terms and derivative graph against the reference path.

Oracle: the Witkin loop (``solver.step`` and ``deriv_eval``) on the same scene. The CPU's spring
scatter term and the reference's per-particle gather do the same operations in the same order, so
every comparison is bit for bit:

- a spring set without a zero rest length (in the system's precision) gets the scatter term
  without the law's r == 0 test, a group of springs an element (``spring_scatter_group``); with
  one, the general term;
- ``system.derivative`` on the CPU replays a graph with the time in a clock array; recorded into
  a caller's own CPU capture, the caller's graph evaluates at the time of the recorded call.
"""

from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels.forces import spring_walks as spring_kernels

STEPS = 25
DT = 2.0e-3


# f = (0, 0, 0.05 sin 5t) - 0.01 v   (time-dependent: a wrong evaluation time shows)
@wp.func
def breeze(x: Any, v: Any, t: Any):
    return type(x)(type(t)(0.0), type(t)(0.0), type(t)(0.05) * wp.sin(type(t)(5.0) * t)) - type(t)(0.01) * v


BREEZE = pd.Field(breeze)  # one Field object: the scenes share their generated code


def scene(precision, rest=None):
    """A 4 x 4 cloth (every rest length > 0), nailed at one corner, under gravity and a breeze; with
    ``rest``, one more spring of that rest length between two free particles."""
    b = pd.Builder()
    grid = b.add_cloth_grid(4, 4, 0.05, origin=(-0.1, 0.5, 0.0), mass=0.01, stiffness=100.0, damping=0.02)
    b.nail(grid[0, 0])
    if rest is not None:
        b.add_spring(grid[3, 3], grid[1, 2], 60.0, 0.01, rest_length=rest)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(BREEZE)
    system = b.build(device="cpu", precision=precision)
    system.check_stability = False
    return system


def scatter_law(system):
    springs = next(f for f in system.forces if isinstance(f, pd.Springs))
    (term,) = springs.fused_terms(system)
    return term.func


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("rest, law", [(None, "with_rest"), (0.0, "general")])
def test_scatter_term_follows_the_rest_lengths_and_matches_the_reference(precision, rest, law):
    fast, ref = scene(precision, rest), scene(precision, rest)
    expected = spring_kernels.spring_scatter_group if law == "with_rest" else spring_kernels.spring_scatter
    assert scatter_law(fast) is expected
    solver = pd.SymplecticEuler()
    fast.run(solver, DT, STEPS)
    assert fast.stepper(solver, DT).fused
    for _ in range(STEPS):
        solver.step(ref, DT)
    assert fast.positions().tobytes() == ref.positions().tobytes()
    assert fast.velocities().tobytes() == ref.velocities().tobytes()
    y = ref.get_state()
    a = ref.deriv_eval(y, 0.3).numpy().copy()
    b = fast.derivative(y, 0.3).numpy()
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_derivative_recorded_in_a_callers_cpu_capture_replays_the_time_of_that_call(precision):
    system = scene(precision)
    rng = np.random.default_rng(7)
    y0 = system.positions(), system.velocities()
    y = np.concatenate([y0[0] + 0.01 * rng.standard_normal(y0[0].shape), y0[1]]).reshape(-1)
    y = wp.array(y, dtype=system.precision.scalar, device="cpu")
    captured, direct, ref = (wp.empty_like(y) for _ in range(3))
    system.derivative(y, 0.0, out=captured)  # recorded and allocated outside the capture
    with wp.ScopedCapture(device="cpu") as capture:
        system.derivative(y, 0.37, out=captured)
    system.derivative(y, 1.9, out=direct)  # the clock now holds 1.9
    captured.zero_()
    wp.capture_launch(capture.graph)
    system.deriv_eval(y, 0.37, out=ref)
    assert captured.numpy().tobytes() == ref.numpy().tobytes()
    system.deriv_eval(y, 1.9, out=ref)
    assert direct.numpy().tobytes() == ref.numpy().tobytes()
    assert not np.array_equal(captured.numpy(), direct.numpy())  # the time matters in this scene
