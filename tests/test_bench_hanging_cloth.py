"""``particledyn bench accuracy --problems hanging-cloth-N``: the built-in hanging cloth against a
fine float64 reference whose own error is measured by halving its step, every solver that can run it
(implicit Euler with each preconditioner among them); not in the default study."""

import pytest

from particledyn import scenes
from particledyn.bench import accuracy, build_parser, problems
from particledyn.bench.accuracy import sweeps
from particledyn.solvers import make_solver


def test_not_in_the_default_study_but_on_request():
    assert [p.name for p in problems.problems(quick=True)] == list(problems.DEFAULT_PROBLEMS)
    assert "hanging-cloth" not in " ".join(problems.DEFAULT_PROBLEMS)
    args = build_parser().parse_args(["accuracy", "--problems", "hanging-cloth-64"])
    assert args.problems == ["hanging-cloth-64"]


def test_the_problem_is_the_built_in_scene_and_its_steps_follow_each_solvers_limit():
    p = problems.hanging_cloth(12, 0.02)
    scene = scenes.get_scene("hanging-cloth")
    ours, theirs = p.build().build(device="cpu"), scene.builder(12).build(device="cpu")
    assert (ours.positions() == theirs.positions()).all() and (ours.masses == theirs.masses).all()
    interval = p.duration / p.saves
    for name in ("verlet", "symplectic-euler", "rk4", "midpoint"):
        limit = theirs.max_stable_dt(make_solver(name))
        assert p.dt0_for(name) <= 0.8 * limit * (1 + 1e-9) and p.dt0_for(name) > 0.4 * limit
        assert abs(interval / p.dt0_for(name) - round(interval / p.dt0_for(name))) < 1e-6  # whole steps a save
    assert p.dt0_for("implicit-euler:multigrid") == interval
    assert set(p.solvers) == {"verlet", "symplectic-euler", "rk4", "midpoint", "euler", "rk45", "dop853",
                              "implicit-euler:jacobi", "implicit-euler:multigrid", "bdf2:jacobi", "bdf2:multigrid"}


def test_the_variants_are_implicit_euler_with_each_preconditioner():
    for name, pre in (("implicit-euler:jacobi", "jacobi"), ("implicit-euler:multigrid", "multigrid")):
        solver = sweeps._maker(name)()
        assert solver.name == "implicit-euler" and solver.preconditioner == pre
        assert sweeps.ORDERS[name] == 1


@pytest.mark.slow
def test_a_small_study_runs_every_solver_against_a_measured_reference(tmp_path):
    args = build_parser().parse_args(["accuracy", "--quick", "--problems", "hanging-cloth-64", "--precision",
                                      "float64", "--no-peer", "--levels", "2"])
    args.problems = ["hanging-cloth-8"]  # (the API takes any size; the option lists 64 and 128)
    args.duration = 0.02
    study = accuracy.work_precision(args, log=lambda message: None)
    info = study["problems"]["hanging-cloth-8"]
    assert info["reference"].startswith("rk4 float64")
    (check,) = info["reference_checks"].values()
    assert 0.0 < check < 1e-8 and info["reference_floor"] == check  # RK4 at a quarter of its limit
    ran = {r["solver"] for r in study["runs"]}
    assert ran == set(problems.HANGING_CLOTH_SOLVERS)
    ok = [r for r in study["runs"] if r["status"] == "ok"]
    assert {r["solver"] for r in ok} == ran  # each is stable at the start of its sweep
    # implicit Euler's error is first order: halving dt about halves it
    for name in ("implicit-euler:jacobi", "implicit-euler:multigrid"):
        e = [r["error"] for r in sorted(ok, key=lambda r: -r["dt"]) if r["solver"] == name]
        assert len(e) == 2 and 1.5 < e[0] / e[1] < 2.7, e
    # the two preconditioners solve the same system to the same tolerance: the same error
    by = {(r["solver"], round(r["dt"], 12)): r["error"] for r in ok}
    dts = {dt for (s, dt) in by if s == "implicit-euler:jacobi"}
    for dt in dts:
        assert by[("implicit-euler:multigrid", dt)] == pytest.approx(by[("implicit-euler:jacobi", dt)], rel=1e-3)
    assert any(s["problem"] == "hanging-cloth-8" for s in study["summary"])
    paths = accuracy.write_outputs(study, str(tmp_path), log=lambda message: None)
    png = [p for p in paths if p.endswith("accuracy_hanging-cloth-8.png")]
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return
    assert png and open(png[0], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
