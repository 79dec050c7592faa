"""Per-evaluation cost of RK45 / DOP853 through ``system.run`` on the accuracy study's cloth (CPU, float64).

Process CPU time of a run over the cloth's 1 s (10 outer steps of 0.1 s, as the accuracy bench
takes them) divided by the system's evaluation count; a few repeats, the median printed.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python docs/accuracy/eval_cost.py [--size 32] [--repeats 3]
"""

import argparse
import statistics
import time

import warp as wp

import particledyn as pd
from particledyn.bench.problems import cloth


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--solvers", default="dop853:1e-9,rk45:1e-7,dop853:1e-6")
    ap.add_argument("--precision", default="float64")
    args = ap.parse_args()
    wp.config.quiet = True
    problem = cloth(args.size)
    for spec in args.solvers.split(","):
        name, tol = spec.split(":")
        cls = {"dop853": pd.DOP853, "rk45": pd.RK45}[name]
        costs, evals = [], None
        for r in range(args.repeats + 1):  # the first run warms up (kernel loads, graph recording)
            system = problem.build().build(device="cpu", precision=args.precision)
            solver = cls(rtol=float(tol), atol=float(tol))
            t0 = time.process_time()
            system.run(solver, problem.duration / 10, 10)
            cpu = time.process_time() - t0
            if r:
                costs.append(cpu / system.eval_count)
                evals = system.eval_count
        print(f"{name} tol {tol}: {evals} evaluations, {1e6 * statistics.median(costs):.1f} us per evaluation "
              f"(runs: {', '.join(f'{1e6 * c:.1f}' for c in costs)})", flush=True)


if __name__ == "__main__":
    main()
