"""The claims of the work-precision study at scale (``particledyn.bench.accuracy.scale``): the
floors below which nothing is claimed (the reference's own error and the float32 twin's distance),
the horizon, the reference's choice with the twin's cost, and the hanging cloth's sensitivity
that makes the twin necessary."""

import math

import numpy as np
import pytest

from particledyn.bench import build_parser, problems
from particledyn.bench.accuracy import scale, sweeps


def test_the_floors_are_ten_times_the_larger_of_the_references_error_and_the_twins_at_each_save():
    check = [1e-6, 2e-6]  # checked over the first 2 of 4 saves
    twin = [1e-7, 5e-6, 1e-5, 1e-3]
    floors = scale.claim_floors(check, twin, 4)
    # saves 1-2: max(check, twin); saves 3-4 unchecked: the reference's error there is unknown, nothing claimed
    assert floors[:2] == pytest.approx([1e-5, 5e-5]) and np.isinf(floors[2:]).all()
    assert scale.claim_floors(check, None, 2) == pytest.approx([1e-5, 2e-5])  # float64: no twin
    assert scale.claim_floors([1e-6, 2e-6, 1e-6], [1e-7, 5e-6, 1e-5], 3) == pytest.approx([1e-5, 5e-5, 1e-4])


def test_the_horizon_is_the_last_save_of_the_first_run_of_saves_that_allow_the_level():
    assert scale.claim_horizon([1e-5, 5e-4, 2e-3, 1e-4], 1e-3) == 1  # (the 4th save is past a failing one)
    assert scale.claim_horizon([1e-5, 5e-4], 1e-3) == 1
    assert scale.claim_horizon([2e-3, 1e-5], 1e-3) == 0  # none from the first save on: the first save


def test_the_reference_leaves_room_for_its_twins():
    cands = [("rk4", 1e-4), ("rk4", 2e-4)]
    costs = [1e-3, 1e-3]  # 10 s and 5 s runs over 1 s
    assert scale.choose_reference(cands, costs, 1.0, 10, 30.0) == (0, 10)  # run + check: 30 s
    assert scale.choose_reference(cands, costs, 1.0, 10, 30.0, extra=1.0) == (1, 10)  # + a twin: 40 s > 30 s
    # the first whose run and twin fit, checked over what is left: 10 + 10 + 2 s a save -> 3 saves in 26 s
    assert scale.choose_reference(cands, costs, 1.0, 10, 26.0, extra=1.0) == (1, 10)
    assert scale.choose_reference(cands[:1], costs[:1], 1.0, 10, 26.0, extra=1.0) == (0, 3)
    assert scale.choose_reference(cands[:1], costs[:1], 1.0, 10, 21.0, extra=1.0) is None


def _study(precision, solvers="symplectic-euler,rk4", size=12, duration=0.05):
    from particledyn.bench import accuracy

    args = build_parser().parse_args(["accuracy", "--problems", f"hanging-cloth-{size}", "--duration", str(duration),
                                      "--solvers", solvers, "--no-peer", "--levels", "2", "--budget", "60",
                                      "--precision", precision])
    return accuracy.work_precision(args, log=lambda message: None)


def test_the_float32_twin_is_the_references_method_and_step_in_float32_against_an_independent_run():
    study = _study("float32")
    info = study["problems"]["hanging-cloth-12"]
    ref = info["reference_detail"]
    p = problems.hanging_cloth(12, 0.05)
    interval = p.duration / p.saves
    per_save = int(round(interval / ref["dt"]))
    runs = {prec: sweeps._simulate(p, p.build(), "cpu", prec, sweeps._maker(ref["solver"]), interval / per_save,
                                   per_save, math.inf) for prec in ("float64", "float32")}
    twin = sweeps._errors(runs["float32"]["positions"], runs["float64"]["positions"], p.scale)
    assert np.allclose(ref["twin_curves"]["float32"], twin, rtol=1e-9, atol=0.0) and (twin > 0).all()
    # the claims: 10x the larger of the two at each save, the end's, the RMS's and the horizon's
    floors = 10 * np.maximum(ref["check_curve"], twin)
    claims = ref["claims"]["float32"]
    assert np.allclose(claims["curve"], floors) and claims["error"] == pytest.approx(floors[-1])
    assert claims["rms_error"] == pytest.approx(np.sqrt(np.mean(floors**2)))
    assert ref["mid_index"] == scale.claim_horizon(floors, 1e-3)
    assert ref["mid_time_s"] == pytest.approx((ref["mid_index"] + 1) * interval)
    # each run's marks follow its precision's claims
    for r in (r for r in study["runs"] if r["status"] == "ok"):
        assert r["at_floor"] == (r["error"] < claims["error"])
        assert r["mid_at_floor"] == (r["mid_error"] < claims["curve"][ref["mid_index"]])
        assert r["mid_error"] == r["save_errors"][ref["mid_index"]]
    text = accuracy_markdown(study)
    assert "float32 twin" in text and f"t = {ref['mid_time_s']:g} s" in text


def accuracy_markdown(study):
    from particledyn.bench.accuracy import summary_markdown
    return summary_markdown(study)


def test_float64_sweeps_have_no_twin_and_claim_down_to_the_references_error():
    study = _study("float64", solvers="verlet")
    ref = study["problems"]["hanging-cloth-12"]["reference_detail"]
    assert ref["twin_curves"] == {}
    assert np.allclose(ref["claims"]["float64"]["curve"], 10 * np.asarray(ref["check_curve"]))


def test_the_hanging_cloths_fall_is_unstable_while_rk4_converges_on_it():
    """The reason for the twin: at 32 x 32 a perturbation of 1e-12 m of the initial positions grows
    more than 1e5-fold within 0.4 s, while RK4's step halving converges at order 4 (differences
    falling 16x a halving) over the same span: the reference is accurate, the motion is sensitive."""
    p = problems.hanging_cloth(32, 0.4)
    interval = p.duration / p.saves
    base = int(round(interval / (0.8 * p.params["stable_dt"]["rk4"])))

    class Perturbed:
        def __init__(self, eps):
            self.builder, self.eps = p.build(), eps

        def build(self, device=None, precision="float32"):
            system = self.builder.build(device=device, precision=precision)
            y = system.get_state().numpy().reshape(2, -1, 3)  # [x, v]
            rng = np.random.default_rng(7)
            y[0, ~system.nailed] += self.eps * rng.standard_normal((system.particle_count, 3))[~system.nailed]
            system.set_state(y.reshape(-1))
            return system

    def run(k, eps=0.0):
        r = sweeps._simulate(p, Perturbed(eps), "cpu", "float64", sweeps._maker("rk4"), interval / (k * base),
                             k * base, math.inf)
        assert r["status"] == "ok"
        return r["positions"]
    x1, x2, x4, xp = run(1), run(2), run(4), run(1, 1e-12)
    ratios = sweeps._errors(x1, x2, 1.0) / sweeps._errors(x2, x4, 1.0)
    assert ((ratios > 12) & (ratios < 22)).all(), ratios
    growth = sweeps._errors(x1, xp, 1.0) / 1e-12
    assert growth[-1] > 1e5 and growth[0] < 10, growth


def test_a_run_within_the_floors_still_reaches_the_levels_above_them():
    from particledyn.bench.accuracy.curves import _summary
    from particledyn.bench.accuracy.sweeps import _row

    class P:
        name = "hanging-cloth-9"
    claim = dict(error=0.05, rms_error=0.02, mid_error=5e-4)  # 10x the floors
    study = dict(meta=dict(clock="wall_s"), problems={"hanging-cloth-9": dict(
        levels=(1e-1, 1e-2, 1e-3), reference_floor=1e-9, reference_detail=dict(claim_floor=claim))}, runs=[])
    for solver, wall, err, at in (("verlet", 2.0, 4e-3, True), ("bdf2:multigrid", 1.0, 0.2, False)):
        study["runs"].append(_row(P, "float32", "particledyn", solver, "fixed dt", status="ok", wall_s=wall,
                                  evals=10, error=err, rms_error=err, mid_error=err / 10, at_floor=at,
                                  rms_at_floor=at, mid_at_floor=False))
    got = {(e["metric"], e["level"]): e for e in _summary(study)}
    # at the end only 1e-1 is above the floor (0.05): Verlet, within the floor, reaches it (bounded by its run)
    assert {lv for (m, lv) in got if m == "error"} == {1e-1}
    assert got[("error", 1e-1)]["first"] == "verlet f32" and got[("error", 1e-1)]["bounded"]
    # at the horizon (floor 5e-4) every level is listed; BDF2's 0.02 reaches 1e-1 first (1 s), only Verlet 1e-3
    assert got[("mid_error", 1e-1)]["first"] == "bdf2:multigrid f32"
    assert got[("mid_error", 1e-3)]["first"] == "verlet f32"
