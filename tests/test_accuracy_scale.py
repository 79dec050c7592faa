"""The work-precision study at scale (``particledyn.bench.accuracy.scale``): the reference's own
error by step halving, which solver reaches each error level first, the reference's choice under
a budget, the interleaved sweeps, and a small hanging cloth whose errors fall with dt."""

import math

import numpy as np
import pytest

from particledyn.bench import build_parser, problems
from particledyn.bench.accuracy import scale, sweeps
from particledyn.bench.accuracy.curves import first_to_reach
from particledyn.errors import SceneError


def _positions(problem, name, dt):
    builder = problem.build()
    interval = problem.duration / problem.saves
    per_save = int(round(interval / dt))
    run = sweeps._simulate(problem, builder, "cpu", "float64", sweeps._maker(name), interval / per_save, per_save,
                           math.inf)
    assert run["status"] == "ok"
    return run["positions"]


def test_the_step_halving_estimate_is_the_coarse_runs_error_against_a_much_finer_run():
    p = problems.hanging_cloth(16, 0.02)
    dt = p.reference_candidates[-1][1]  # symplectic Euler (first order) at 0.8 of its stable step
    coarse, half, fine = (_positions(p, "symplectic-euler", dt / k) for k in (1, 2, 16))
    estimate = scale.reference_error(coarse, half, p.scale, 1)
    truth = sweeps._errors(coarse, fine, p.scale)
    assert estimate.shape == (p.saves,) and (truth > 0).all()
    # first order: the estimate 2 |x(dt) - x(dt/2)| is the error of x(dt) to within a few per cent
    # (x(dt/16) itself is 1/16 of it off)
    assert np.allclose(estimate, truth, rtol=0.15), (estimate, truth)
    # the factor 2^p / (2^p - 1): 2 for order 1, 16/15 for order 4
    assert np.allclose(scale.reference_error(coarse, half, 2.0, 4), sweeps._errors(coarse, half, 2.0) * 16 / 15)


def test_first_to_reach_against_a_hand_computed_case():
    curves = {"a": [(1.0, 1e-2, 10), (4.0, 1e-4, 40)], "b": [(2.5, 1e-3, 5), (3.0, 1e-5, 6)]}
    table = {e["level"]: e for e in first_to_reach(curves, [1e-2, 1e-3, 1e-5, 1e-6])}
    # 1e-2: a's cheapest run is there already (an upper bound), b's at 2.5 s
    assert table[1e-2]["first"] == "a" and table[1e-2]["time"] == 1.0 and table[1e-2]["bounded"]
    # 1e-3: a interpolated halfway in log error between 1 s and 4 s: exp(ln 4 / 2) = 2 s, b at 2.5 s
    assert table[1e-3]["first"] == "a" and table[1e-3]["time"] == pytest.approx(2.0)
    assert table[1e-3]["all"] == pytest.approx({"a": 2.0, "b": 2.5}) and not table[1e-3]["bounded"]
    # 1e-5: only b, at its second run; 1e-6: no one
    assert table[1e-5]["first"] == "b" and table[1e-5]["time"] == pytest.approx(3.0)
    assert table[1e-6]["first"] is None and table[1e-6]["all"] == {}
    # levels within 10x of the reference's error are not listed
    assert [e["level"] for e in first_to_reach(curves, [1e-2, 1e-3, 1e-5], floor=5e-4)] == [1e-2]


def test_the_reference_is_the_most_accurate_candidate_that_fits():
    cands = [("rk4", 1e-4), ("rk4", 2e-4), ("symplectic-euler", 4e-4)]
    costs = [1e-3, 1e-3, 2e-3]  # s a step: runs of 10, 5 and 5 s over T = 1 s
    assert scale.choose_reference(cands, costs, 1.0, 10, 40.0) == (0, 10)  # 3 x 10 s fit
    assert scale.choose_reference(cands, costs, 1.0, 10, 15.0) == (1, 10)  # 3 x 5 s fit
    # none fits with a whole-span check: the most accurate whose run fits, checked over the saves that fit
    # (10 s run, 2 s a save at half the step: 2 saves in 14 s)
    assert scale.choose_reference(cands, costs, 1.0, 10, 14.0) == (0, 2)
    assert scale.choose_reference(cands, costs, 1.0, 10, 6.0) == (1, 1)  # 5 s + 1 s a save
    assert scale.choose_reference(cands, costs, 1.0, 10, 5.5) is None  # not even one save checked: none


def test_interleave_runs_every_solvers_first_level_before_any_second():
    class S:
        def __init__(self, name, levels):
            self.name, self.levels = name, list(levels)

        def next_level(self):
            return self.levels.pop(0) if self.levels else None
    order = [(s.name, lv) for s, lv in scale.interleave([S("a", [1, 2, 3]), S("b", [10]), S("c", [5, 6])])]
    assert order == [("a", 1), ("b", 10), ("c", 5), ("a", 2), ("c", 6), ("a", 3)]


def test_the_cli_takes_any_hanging_cloth_size_and_a_budget():
    args = build_parser().parse_args(["accuracy", "--problems", "hanging-cloth-256,hanging-cloth-24", "--budget", "30"])
    assert args.problems == ["hanging-cloth-256", "hanging-cloth-24"] and args.budget == 30.0
    with pytest.raises(SystemExit):
        build_parser().parse_args(["accuracy", "--problems", "hanging-cloth-x"])
    from particledyn.bench import run
    args = build_parser().parse_args(["accuracy", "--problems", "hanging-cloth-8", "--budget", "0"])
    with pytest.raises(SceneError, match="budget"):
        run(args)


def _study(extra, solvers, duration=0.02):
    from particledyn.bench import accuracy

    args = build_parser().parse_args(["accuracy", "--problems", "hanging-cloth-8", "--duration", str(duration),
                                      "--solvers", solvers, "--no-peer"] + extra)
    return accuracy.work_precision(args, log=lambda message: None)


def test_a_small_cloth_errors_fall_with_dt_against_a_measured_reference():
    study = _study(["--levels", "3", "--budget", "60", "--precision", "float64"], "implicit-euler,verlet")
    info = study["problems"]["hanging-cloth-8"]
    ref = info["reference_detail"]
    assert ref["solver"] == "rk4" and ref["checked_span_s"] == pytest.approx(0.02)  # cheap: the whole span
    assert 0.0 < info["reference_floor"] < 1e-8 and len(ref["check_curve"]) == info["saves"]
    for name, order in (("implicit-euler", 1), ("verlet", 2)):
        rows = sorted((r for r in study["runs"] if r["solver"] == name), key=lambda r: -r["dt"])
        assert [r["status"] for r in rows] == ["ok"] * 3 and rows[0]["precision"] == "float64"
        errors = [r["error"] for r in rows]
        assert errors[0] > errors[1] > errors[2] > 0, errors
        # the error over time is the RMS of the per-save errors: at most the largest, at least the smallest
        assert all(r["rms_error"] <= r["max_error"] for r in rows)
        # a full order's drop per halving, give or take: implicit Euler halves, Verlet quarters
        ratio = errors[0] / errors[1] * (rows[1]["dt"] / rows[0]["dt"]) ** order
        assert 0.5 < ratio < 2.0, (name, errors)
    assert {e["metric"] for e in study["summary"]} == {"error", "rms_error", "mid_error"}


def test_runs_that_do_not_fit_are_listed_as_skipped_with_why():
    study = _study(["--levels", "2", "--max-run-seconds", "1e-6", "--budget", "60"], "verlet")
    (row,) = [r for r in study["runs"] if r["solver"] == "verlet"]
    assert row["status"].startswith("skipped (predicted") and "per-run cap" in row["status"]
    assert math.isnan(row["error"])


def test_a_reused_system_runs_as_a_fresh_one():
    p = problems.hanging_cloth(8, 0.02)
    reusing = scale.ReusingBuilder(p.build())
    dt = p.dt0_for("symplectic-euler")
    runs = []
    for builder in (p.build(), reusing, reusing):  # fresh, first build, then reset
        r = sweeps._simulate(p, builder, "cpu", "float32", sweeps._maker("symplectic-euler"), dt,
                             int(round(p.duration / p.saves / dt)), math.inf)
        runs.append(r)
    assert (runs[0]["positions"] == runs[1]["positions"]).all() and (runs[0]["positions"] == runs[2]["positions"]).all()
    assert runs[0]["evals"] == runs[2]["evals"] and runs[0]["steps"] == runs[2]["steps"]
