"""The benchmark modules: the NumPy right-hand side, the work-precision study and its files,
stability in bounded time, and bench arguments that fail as one line before any work."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import particledyn as pd
from particledyn import bench
from particledyn.bench import accuracy, problems, scipy_peer
from particledyn.bench.numpy_rhs import NumpyRHS
from particledyn.cli import main as cli_main

import reference as ref


def _ns(kind="accuracy", **kw):
    a = bench.build_parser().parse_args([kind])
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def _scene():
    """Springs with and without rest length, gravity, drag, a nailed particle, a perturbed state."""
    b = pd.Builder()
    grid = b.add_cloth_grid(4, 3, 0.1, mass=0.02, stiffness=30.0, damping=0.05)
    b.add_spring(grid[0, 0], grid[2, 3], 5.0, 0.02, rest_length=0.0)
    b.nail(grid[0, 1])
    b.add_force(pd.Gravity((0.0, -9.81, 0.5)))
    b.add_force(pd.Drag(0.003))
    system = b.build(precision="float64")
    rng = np.random.default_rng(7)
    system.set_state(system.get_state().numpy() + rng.normal(0.0, 0.02, system.dim))
    return system


def test_numpy_rhs_agrees_with_deriv_eval_and_the_reference_law():
    system = _scene()
    rhs = NumpyRHS(system)
    y = system.get_state().numpy()
    got = rhs(0.0, y)
    np.testing.assert_allclose(got, system.deriv_eval().numpy(), rtol=1e-12, atol=1e-12)
    # and against tests/reference.py's independent spring law
    n = system.particle_count
    x, v = y[: 3 * n].reshape(n, 3), y[3 * n:].reshape(n, 3)
    springs = next(f for f in system.forces if isinstance(f, pd.Springs))
    f = ref.spring_forces(x, v, springs.ends, springs.stiffness, springs.damping, springs.rest_length)
    f += system.masses[:, None] * np.array([0.0, -9.81, 0.5]) - 0.003 * v
    np.testing.assert_allclose(got, ref.deriv(x, v, system.masses, system.nailed, f), rtol=1e-12, atol=1e-12)
    # a batch of states [dim, k] gives each column's derivative
    batch = np.stack([y, 1.01 * y, y[::-1].copy()], axis=1)
    out = rhs(0.0, batch)
    for j in range(3):
        np.testing.assert_allclose(out[:, j], rhs(0.0, batch[:, j]), rtol=1e-13, atol=1e-13)
    assert rhs.calls == 1 + 3 + 3


def test_numpy_rhs_jacobian_sparsity_covers_the_jacobian():
    pytest.importorskip("scipy")
    system = _scene()
    rhs = NumpyRHS(system)
    y = system.get_state().numpy()
    f0 = rhs(0.0, y)
    eps = 1e-6
    jac = np.stack([(rhs(0.0, y + eps * e) - f0) / eps for e in np.eye(system.dim)], axis=1)
    pattern = rhs.jac_sparsity().toarray() != 0
    assert not (np.abs(jac) > 1e-6)[~pattern].any()
    assert pattern.sum() < 0.5 * pattern.size  # and it is sparse


def test_fit_order_and_time_to_reach_on_known_curves():
    dts = [0.1 / 2**j for j in range(6)]
    err = [3.0 * dt**4 for dt in dts]
    slope, n = accuracy.fit_order(dts, err, floor=1e-14)
    assert slope == pytest.approx(4.0) and n == 3
    assert accuracy.fit_order(dts[:1], err[:1], 1e-14) == (None, 1)
    # a straight line in log-log: error 1e-2 at 1 s, 1e-6 at 100 s -> 1e-4 at 10 s
    points = [(1.0, 1e-2, 100), (100.0, 1e-6, 10000)]
    w, evals, bounded = accuracy.time_to_reach(points, 1e-4)
    assert w == pytest.approx(10.0) and evals == pytest.approx(1000.0) and not bounded
    assert accuracy.time_to_reach(points, 1e-1) == (1.0, 100, True)
    assert accuracy.time_to_reach(points, 1e-9) is None


@pytest.mark.slow
def test_work_precision_orders_and_the_closed_form(tmp_path):
    a = _ns(problems=["spring"], solvers=["rk4", "verlet", "dop853"], precision="float64", quick=True, no_peer=True,
            repeats=1, levels=4, tolerances=[1e-4, 1e-8], max_run_seconds=5.0)
    study = bench.work_precision(a, log=lambda m: None)
    orders = {o["solver"]: o for o in study["orders"]}
    for name, theory in (("rk4", 4), ("verlet", 2), ("dop853", 8)):
        assert orders[name]["order"] is not None and abs(orders[name]["order"] - theory) < 0.3, orders[name]
    rows = study["runs"]
    assert {r["mode"] for r in rows if r["solver"] == "dop853"} == {"fixed dt", "tolerance"}
    tol = [r for r in rows if r["mode"] == "tolerance" and r["status"] == "ok"]
    assert all(r["error"] < 30 * r["rtol"] for r in tol)  # DOP853 meets its tolerance against the closed form
    assert study["summary"] and all("fastest" in s for s in study["summary"] if s["level"] >= 1e-4)


@pytest.mark.slow
def test_quick_bench_writes_its_files_and_lists_diverged_runs(tmp_path):
    out = tmp_path / "acc"
    proc = subprocess.run([sys.executable, "-m", "particledyn", "bench", "accuracy", "--quick", "--problems",
                           "spring,cloth", "--solvers", "euler,dop853", "--levels", "3", "--tolerances", "1e-3,1e-6",
                           "--max-run-seconds", "0.3", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "cloth 8x8" in proc.stdout and "| error | fastest |" in proc.stdout
    study = json.loads((out / "accuracy.json").read_text())
    assert {r["problem"] for r in study["runs"]} == {"spring", "cloth"}
    assert any(r["status"].startswith("diverged") for r in study["runs"])  # euler on the cloth: kept, marked
    csv = (out / "accuracy.csv").read_text().splitlines()
    assert csv[0].startswith("problem,precision,impl,solver") and len(csv) == len(study["runs"]) + 1
    assert "## cloth 8x8" in (out / "accuracy.md").read_text()
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "plots skipped: matplotlib is not installed" in proc.stderr
    else:
        for name in ("spring", "cloth"):
            assert (out / f"accuracy_{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if scipy_peer.available():
        assert any(r["impl"] == "scipy" and r["solver"] == "DOP853" for r in study["runs"])
    # without --force the files are not replaced
    again = subprocess.run([sys.executable, "-m", "particledyn", "bench", "accuracy", "--quick", "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "exists" in again.stderr and "--force" in again.stderr and again.stdout == ""
    assert again.stderr.count("\n") == 1


def test_without_scipy_the_peers_are_skipped_and_said_so(monkeypatch):
    monkeypatch.setattr(scipy_peer, "available", lambda: False)
    said = []
    a = _ns(problems=["projectile"], solvers=["rk4"], precision="float64", quick=True, repeats=1, levels=2,
            tolerances=[1e-3], max_run_seconds=5.0)
    study = bench.work_precision(a, log=said.append)
    assert any("SciPy is not installed" in m for m in said)
    assert study["runs"] and not any(r["impl"] == "scipy" for r in study["runs"])
    assert "SciPy not installed" in accuracy.summary_markdown(study)


def test_scipy_peer_matches_the_closed_form():
    pytest.importorskip("scipy")
    p = problems.damped_spring(2.0)
    system = p.build().build(precision="float64")
    for method in ("DOP853", "Radau"):
        r = scipy_peer.run_peer(method, system, system.get_state().numpy(), p.save_times(), rtol=1e-9, atol=1e-12,
                                max_seconds=30.0)
        assert r["status"] == "ok"
        exact = np.stack([p.exact(t) for t in p.save_times()])
        assert np.abs(r["positions"] - exact).max() < 1e-6


# bisections over many runs of three solvers (~4 s): a slow study; test_bench_stability.py holds the
# measured growth per step to the closed form and no growth within the limit
@pytest.mark.slow
def test_measured_stability_limit_respects_the_gershgorin_bound():
    a = _ns(kind="stability", size=4, stiffnesses=[100.0], solvers=["verlet", "euler", "rk45"], bisections=5,
            max_steps=200, duration=0.2, precision="float32")
    rows = {r["solver"]: r for r in bench.stability_limits(a, log=lambda m: None)}
    v = rows["verlet"]
    # the bound is safe: the solver is stable at least up to it, and not absurdly beyond
    assert v["predicted_dt"] <= v["measured_dt"] <= 4 * v["predicted_dt"]
    assert rows["euler"]["predicted_dt"] == 0.0 or math.isnan(rows["euler"]["ratio"])
    # adaptive: stable at any dt; its controller's internal step sits near the method's limit
    assert rows["rk45"]["measured_dt"] == math.inf and 0.3 < rows["rk45"]["omega_h"] < 10.0


def test_bench_cli_prints_a_table(tmp_path):
    # (the run of tests/test_cli_files.py's forced bench: its step kernels compiled once for both)
    out = subprocess.run([sys.executable, "-m", "particledyn", "bench", "throughput", "--sizes", "4",
                          "--solvers", "verlet", "--steps", "2", "--repeats", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "throughput on cpu" in out.stdout and "verlet" in out.stdout
    assert (tmp_path / "throughput.csv").read_text().startswith("device,")


@pytest.mark.parametrize("argv, says", [
    (["throughput", "--sizes", "1"], "--sizes"),
    (["throughput", "--sizes", "4,"], "--sizes"),              # (an empty item was skipped)
    (["accuracy", "--tolerances", "1e-3,,1e-6"], "--tolerances"),
    (["throughput", "--repeats", "0"], "--repeats"),
    (["accuracy", "--levels", "0"], "--levels"),
    (["stability", "--bisections", "-1"], "--bisections"),
    (["accuracy", "--tolerances", "x"], "--tolerances"),
    (["accuracy", "--problems", "clothes"], "unknown problem"),
    (["stability", "--solvers", "rk5"], "unknown solver"),
    (["stability", "--precision", "both"], "accuracy only"),
    (["throughput", "--device", "tpu"], "device 'tpu'"),
])
def test_bad_bench_arguments_are_one_line_not_a_traceback(argv, says, capsys):
    try:
        status = cli_main(["bench", *argv])
    except SystemExit as e:
        status = e.code
    err = capsys.readouterr().err
    assert status == 2 and says in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_an_unwritable_out_is_refused_before_the_benchmark_runs(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    # the benchmark's own check (bench.run from Python, python -m particledyn.bench) ...
    with pytest.raises(pd.SceneError, match="cannot create the --out folder"):
        bench.run(_ns(kind="stability", out=str(blocker / "sub")))
    # ... and the command line's: one line, and nothing ran
    status = cli_main(["bench", "stability", "--out", str(blocker / "sub")])
    captured = capsys.readouterr()
    assert status == 2 and "--out" in captured.err and "cannot create" in captured.err
    assert captured.err.count("\n") == 1
    assert captured.out == ""
    assert blocker.read_text() == "not a folder"
