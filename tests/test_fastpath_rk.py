"""RK45 and DOP853 on the fast path (fused stages, one native call per internal step) against their
reference path (``solver.step``: the Witkin loop's ``deriv_eval`` and one launch per combination).

Oracle: the reference path on a second copy of the same scene. The fused stages do the reference's
floating-point operations in its order (the fused derivative's, rk_stage's sums, the error kernels'
and the same error sums), so on the CPU the states, the step counts and the evaluation counts must be
equal bit for bit; on CUDA to rounding. Where the fast path cannot apply (a force with only
``apply``) the stages run one ``system.derivative`` call each: still the reference's bits.
"""

import importlib
import math
from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.solvers.embedded import FusedSteps

from test_fastpath import ULPS, Push, assert_close, assert_same, assert_states_close, cloth_scene, planes_scene, state

SOLVERS = {"rk45": pd.RK45, "dop853": pd.DOP853}
#: Tolerances per precision (float32: the defaults' order, float64: tight enough for many steps).
TOLERANCES = {"float32": dict(rtol=1e-4, atol=1e-5), "float64": dict(rtol=1e-9, atol=1e-9)}
#: Fixed steps [s] within each method's own stability limit on the spring cloth (omega_max ~ 450 rad/s).
FIXED_DT = {"rk45": 1.5e-3, "dop853": 5e-3}


def stage_coefficient_sum(name: str) -> float:
    """The largest sum_j |a_ij| of the method's stage arguments: the reach of a stage sum's rounding."""
    rows = importlib.import_module(f"particledyn.solvers.{name}")._A
    rows = rows.values() if isinstance(rows, dict) else rows
    return max(sum(abs(float(a)) for a in (row.values() if isinstance(row, dict) else row)) for row in rows)


def spring_cloth(device="cpu", precision="float64", size=4, push=False):
    """A size x size cloth (structural, shear, bend springs), two corners nailed, gravity and drag:
    springs first, so the fused derivative sums the reference's terms in its order."""
    b = pd.Builder()
    g = b.add_cloth_grid(size, size, 0.1, origin=(0.0, 1.0, 0.0), mass=0.02, stiffness=200.0, damping=0.05)
    b.nail([g[0, 0], g[0, -1]])
    if push:  # (the first force after the springs: the fused derivative adds it right after them)
        b.add_force(Push())
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.01))
    system = b.build(device=device, precision=precision)
    return system


@pytest.fixture
def fused_calls(monkeypatch):
    """The fast path's internal step attempts (FusedSteps.step calls), as (t, h)."""
    calls = []
    step = FusedSteps.step

    def counted(self, t, h):
        calls.append((float(t), float(h)))
        return step(self, t, h)

    monkeypatch.setattr(FusedSteps, "step", counted)
    return calls


def make(name, precision, adaptive):
    return SOLVERS[name](**TOLERANCES[precision]) if adaptive else SOLVERS[name](adaptive=False)


def assert_counts(fs, rs, fast, ref):
    assert (fs.accepted_steps, fs.rejected_steps) == (rs.accepted_steps, rs.rejected_steps)
    assert fs.step_size == rs.step_size
    assert fast.eval_count == ref.eval_count


@pytest.mark.parametrize("adaptive", [True, False], ids=["adaptive", "fixed"])
@pytest.mark.parametrize("name", list(SOLVERS))
def test_fused_stages_equal_the_reference(device, precision, name, adaptive, fused_calls):
    ref, fast = spring_cloth(device, precision), spring_cloth(device, precision)
    dt, steps = (0.02, 6) if adaptive else (FIXED_DT[name], 12)
    rs, fs = make(name, precision, adaptive), make(name, precision, adaptive)
    for _ in range(steps):
        rs.step(ref, dt)
    fast.run(fs, dt, steps // 2)
    fast.run(fs, dt, steps - steps // 2)
    assert len(fused_calls) == fs.accepted_steps + fs.rejected_steps > 0  # every internal step was fused
    if adaptive:
        assert rs.accepted_steps > steps  # the controller took several internal steps per outer step
    else:
        assert rs.accepted_steps == steps and rs.rejected_steps == 0
    what = f"{name} {precision} adaptive={adaptive}"
    assert np.abs(ref.positions() - spring_cloth(device, precision).positions()).max() > 1e-3  # it moved
    if device == "cpu" or not adaptive:
        (assert_same if device == "cpu" else assert_close)(fast, ref, what)
        assert_counts(fs, rs, fast, ref)
        return
    # On CUDA the two paths round differently (FMA contraction, the reference's atomics), and the
    # controller's accept / reject sequence is not continuous in the state: on the CPU a 1-ulp
    # perturbation of the initial state takes DOP853 (f64, rtol 1e-9) from 23 accepted + 6 rejected
    # steps to 24 + 4 and moves the end state by 8e-10, the size of the tolerance. So the oracle is
    # the reference's fixed-step path along the fast path's own accepted steps (an attempt is
    # rejected when the next one starts from the same t): the same stages, to rounding.
    accepted = [h for k, (t, h) in enumerate(fused_calls) if k + 1 == len(fused_calls) or fused_calls[k + 1][0] != t]
    assert len(accepted) == fs.accepted_steps and len(fused_calls) - len(accepted) == fs.rejected_steps
    replay, rr = spring_cloth(device, precision), make(name, precision, adaptive=False)
    replay.check_stability = False  # (the controller may step past the fixed-step limit; it keeps the error small)
    for h in accepted:
        rr.step(replay, h)
    assert rr.accepted_steps == len(accepted)
    a, b = state(replay), state(fast)
    # ULPS is RK45's bound (its stage sums' coefficients add up to at most 24.7 per row); DOP853's
    # reach 96.1, and its stage sums' rounding with them (on an H100: 510 and 320 eps * scale in
    # float32 and float64 along ~12 and ~23 accepted steps)
    ulps = ULPS * max(1.0, stage_coefficient_sum(name) / stage_coefficient_sum("rk45"))
    assert_states_close(b, a, f"{what}, against the replayed reference", ulps)
    # and the adaptive reference is within the tolerance of both (the paths' step sequences differ)
    tol = TOLERANCES[precision]
    assert np.abs(state(ref) - b).max() <= 100 * (tol["atol"] + tol["rtol"] * float(np.abs(a).max())), what


@pytest.mark.parametrize("name", list(SOLVERS))
def test_rejected_steps_and_mixed_paths_equal_the_reference(name, fused_calls):
    # a first step far too large for the tolerance (rejections), then run, step and run again
    # alternately: the FSAL stage passes between the paths' own buffers (re-evaluated, as after an edit)
    ref, fast = spring_cloth(size=5), spring_cloth(size=5)
    rs = SOLVERS[name](rtol=1e-10, atol=1e-10, **({"first_step": 0.05} if name == "dop853" else {}))
    fs = SOLVERS[name](rtol=1e-10, atol=1e-10, **({"first_step": 0.05} if name == "dop853" else {}))
    for k in range(6):
        rs.step(ref, 0.015)
        if k % 3 == 1:
            fs.step(fast, 0.015)
        else:
            fast.run(fs, 0.015, 1)
    assert rs.rejected_steps > 0 and fused_calls
    assert_same(fast, ref, name)
    assert (fs.accepted_steps, fs.rejected_steps, fs.step_size) == (rs.accepted_steps, rs.rejected_steps, rs.step_size)
    assert fast.eval_count == ref.eval_count + 4  # each of the 4 switches of path evaluates the first stage again


@pytest.mark.parametrize("name", list(SOLVERS))
def test_set_state_between_runs_equals_the_reference(name):
    ref, fast = spring_cloth(), spring_cloth()
    rs, fs = SOLVERS[name](rtol=1e-8, atol=1e-8), SOLVERS[name](rtol=1e-8, atol=1e-8)
    for system, advance in ((ref, lambda k: [rs.step(ref, 0.01) for _ in range(k)]),
                            (fast, lambda k: fast.run(fs, 0.01, k))):
        advance(3)
        y = system.get_state().numpy()
        y[5] += 0.01  # an edit: the first stage is stale
        system.set_state(y)
        advance(2)
    assert_same(fast, ref, name)
    assert_counts(fs, rs, fast, ref)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_every_force_scene_and_planes_match_the_reference(name, fused_calls):
    # every built-in force (angle springs and the mouse spring interleave with the springs in the CPU's
    # scatter pass: equal to rounding), and colliders (contact forces in the stages: bits)
    for scene, exact in ((lambda: cloth_scene(precision="float64", every=True), False),
                         (lambda: planes_scene(precision="float64"), True)):
        ref, fast = scene(), scene()
        rs, fs = SOLVERS[name](rtol=1e-8, atol=1e-8), SOLVERS[name](rtol=1e-8, atol=1e-8)
        count = len(fused_calls)
        for _ in range(8):
            rs.step(ref, 0.01)
        fast.run(fs, 0.01, 8)
        assert len(fused_calls) > count
        (assert_same if exact else assert_close)(fast, ref, name)
        if exact:
            assert_counts(fs, rs, fast, ref)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_a_force_with_only_apply_falls_back_to_the_derivative_per_stage(name, fused_calls):
    ref, fast = spring_cloth(push=True), spring_cloth(push=True)
    rs, fs = SOLVERS[name](rtol=1e-8, atol=1e-8), SOLVERS[name](rtol=1e-8, atol=1e-8)
    for _ in range(4):
        rs.step(ref, 0.01)
    fast.run(fs, 0.01, 4)
    assert not fused_calls
    assert_same(fast, ref, name)
    assert_counts(fs, rs, fast, ref)


# f = (0, 0, 0) until t = 0.03 s, then NaN: a blow-up the controller cannot step past
@wp.func
def poison(x: Any, v: Any, t: Any):
    s = type(t)(0.0)
    if t > type(t)(0.03):
        s = type(t)(wp.nan)
    return type(x)(s, s, s)


POISON = pd.Field(poison)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_instability_message_names_the_step_time_and_particle_as_the_reference(name, fused_calls):
    messages = []
    for path in ("reference", "fast"):
        b = pd.Builder()
        g = b.add_cloth_grid(4, 4, 0.1, origin=(0.0, 1.0, 0.0), mass=0.02, stiffness=200.0, damping=0.05)
        b.nail([g[0, 0], g[0, -1]])
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_force(POISON)
        system = b.build(precision="float64")
        solver = SOLVERS[name](rtol=1e-8, atol=1e-8, max_steps=50)
        with pytest.raises(pd.InstabilityError) as info:
            for _ in range(10):
                if path == "reference":
                    solver.step(system, 0.01)
                else:
                    system.run(solver, 0.01, 1)
        e = info.value
        assert e.step == 3 and 0.03 <= e.time < 0.04 and 0 <= e.particle < 16, str(e)
        messages.append((str(e), e.step, e.time, e.particle))
    assert fused_calls
    assert messages[0] == messages[1]
