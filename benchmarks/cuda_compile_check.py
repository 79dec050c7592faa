"""Compiles the fast path's CUDA kernels for sm_90 without a GPU (NVRTC), to catch CUDA-only
compile errors before a GPU session: every fused solver kernel, the fused derivative and the
scatter-free (gather) force terms, for the every-force scene of benchmarks/gpu_check.py.

    python benchmarks/cuda_compile_check.py
"""

from __future__ import annotations

import sys

import warp as wp

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from gpu_check import scene  # noqa: E402

import particledyn as pd  # noqa: E402
from particledyn.fused import compose  # noqa: E402
from particledyn.kernels import stepper as sk  # noqa: E402
from particledyn.kernels.solvers import cg, dop853, explicit, implicit, rk45, symplectic  # noqa: E402
from particledyn.solvers.implicit import compose_jacobians  # noqa: E402
from particledyn.solvers.dop853 import pattern  # noqa: E402
from particledyn.solvers.explicit import _FusedRungeKutta  # noqa: E402

wp.config.quiet = True


def main() -> int:
    failures = 0
    for precision in ("float32", "float64"):
        system = scene(precision, "cpu")
        # the GPU's terms (gathers, no scatter) on the CPU system, compiled for the GPU
        pd.Springs.layouts["cpu"], pd.AngleSprings.layouts["cpu"] = pd.Springs.layouts["cuda"], "gather"
        comp = compose(system)
        ev = sk.Evaluation(comp, system.precision, cpu=False)
        kernels = [sk.make_derivative_kernel(ev), symplectic.make_symplectic_euler_step(ev),
                   *symplectic.make_verlet_steps(ev), explicit.make_rk_stage(ev),
                   *(explicit.make_rk_stage(ev, kind) for stages in (4, 2, 1)  # RK4's, midpoint's, Euler's stages
                     for kind in _FusedRungeKutta.stage_kinds(stages)),
                   rk45.make_fused_stage(ev), dop853.make_fused_stage(ev, *pattern())]
        jac = compose_jacobians(system)
        if jac is not None:  # implicit Euler: its fused kernels and the PCG's
            pcg = cg.make_pcg_kernels(system.precision, cpu=False)
            kernels += [implicit.make_implicit_prepare(ev, jac, pcg), implicit.make_implicit_product(ev, jac, pcg),
                        implicit.make_implicit_finish(ev), pcg.init, pcg.update, pcg.alpha, pcg.beta, pcg.direction]
        for k in kernels:
            try:
                wp.compile_aot_module(k.module, arch=90)
                print(f"{precision} {k.key}: compiled for sm_90")
            except Exception as e:  # noqa: BLE001
                failures += 1
                print(f"{precision} {k.key}: FAILED {type(e).__name__}: {e}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
