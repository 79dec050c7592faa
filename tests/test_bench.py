"""The benchmark module: work-precision and stability tables hold what they claim."""

import math
import subprocess
import sys

import numpy as np

from particledyn import bench



def _ns(**kw):
    a = bench.build_parser().parse_args([kw.pop("kind", "accuracy")])
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def test_work_precision_errors_fall_at_the_solvers_order():
    a = _ns(size=5, duration=0.05, dt0=2e-3, levels=3, repeats=1, solvers=["rk4", "symplectic-euler"],
            precision="float64", stiffness=100.0)
    rows = bench.work_precision(a)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    for name, order in (("rk4", 4), ("symplectic-euler", 1)):
        err = np.array([r["error"] for r in rows if r["solver"] == name])
        dts = np.array([r["dt"] for r in rows if r["solver"] == name])
        slope = np.polyfit(np.log(dts), np.log(err), 1)[0]
        assert abs(slope - order) < 0.5, (name, err)
        assert all(r["error"] > 10 * r["reference_error"] for r in rows if r["solver"] == name)


def test_measured_stability_limit_respects_the_gershgorin_bound():
    a = _ns(kind="stability", size=4, stiffnesses=[100.0], solvers=["verlet", "euler"], bisections=5,
            max_steps=200, duration=0.2)
    rows = {r["solver"]: r for r in bench.stability_limits(a)}
    v = rows["verlet"]
    # the bound is safe: the solver is stable at least up to it, and not absurdly beyond
    assert v["predicted_dt"] <= v["measured_dt"] <= 4 * v["predicted_dt"]
    assert rows["euler"]["predicted_dt"] == 0.0 or math.isnan(rows["euler"]["ratio"])


def test_bench_cli_prints_a_table(tmp_path):
    out = subprocess.run([sys.executable, "-m", "particledyn", "bench", "throughput", "--sizes", "4",
                          "--solvers", "euler", "--steps", "2", "--repeats", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "throughput on cpu" in out.stdout and "euler" in out.stdout
    assert (tmp_path / "throughput.csv").read_text().startswith("device,")
