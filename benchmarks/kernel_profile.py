"""A window of one workload's kernels for Nsight Compute: the scene is built, compiled and warmed up
outside the window, then a few steps (and for self-contact one rebuild and one check) run between
cuProfilerStart and cuProfilerStop, so that

    ncu --profile-from-start off --clock-control none --section SpeedOfLight --section WarpStateStats \
        python benchmarks/kernel_profile.py --case batch32

profiles exactly those launches (graph nodes one by one) and nothing of the set-up. Cases:

- ``batch32``: 4,096 worlds of the 32 x 32 benchmark cloth, the batch's default form (on CUDA the
  shared-memory step), 2 steps of symplectic Euler;
- ``cloth2048``: one 2048 x 2048 benchmark cloth, 2 steps (the batch target's yardstick);
- ``selfcontact1024``: ``self_contact_cost.py``'s two-layer 1024 x 1024 cloth after 600 settling steps,
  4 steps, then one rebuild of the lists and one check (the drift pass) at the state reached.

Without ncu it runs the same launches and prints their wall time (the window's size, nothing more).
``benchmarks/gpu_run.sh profile`` runs the three under ncu on a card.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import time


def profiler(on: bool) -> None:
    """cuProfilerStart / cuProfilerStop on the current context (Warp's primary context), if the driver
    library is there."""
    try:
        lib = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return
    (lib.cuProfilerStart if on else lib.cuProfilerStop)()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("batch32", "cloth2048", "selfcontact1024"), required=True)
    parser.add_argument("--device", default="cuda:0")
    parser.add_argument("--smoke", action="store_true", help="the same launches at toy sizes (a check on the CPU)")
    args = parser.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import particledyn as pd
    from particledyn.bench import cloth_scene

    device = wp.get_device(args.device)
    solver = pd.SymplecticEuler()
    if args.case == "batch32":
        worlds = 8 if args.smoke else 4096
        builder = cloth_scene(8 if args.smoke else 32)
        batch = pd.Batch(builder, worlds, {"stiffness_scale": np.linspace(0.8, 1.2, worlds)}, device=device)
        dt = 1e-4
        batch.run("symplectic-euler", dt, 2)

        def window():
            batch.run("symplectic-euler", dt, 2)
    elif args.case == "cloth2048":
        system = cloth_scene(16 if args.smoke else 2048).build(device=device)
        dt = 1e-4
        system.run(solver, dt, 2)

        def window():
            system.run(solver, dt, 2)
    else:
        sys.path.insert(0, __file__.rsplit("/", 1)[0])
        from self_contact_cost import scene

        system = scene(pd, 16 if args.smoke else 1024, True).build(device)
        dt = 0.5 * system.max_stable_dt(solver)
        contact = system.forces[-1]
        system.run(solver, dt, 4)
        system.run(solver, dt, 6 if args.smoke else 600)
        x = wp.array(system.positions(), dtype=system.precision.vec3, device=device)
        v = wp.array(system.velocities(), dtype=system.precision.vec3, device=device)
        contact.rebuild(system, x, v)
        check = contact.prepare(system, x, v)[0]
        check()

        def window():
            system.run(solver, dt, 4)
            contact.rebuild(system, x, v)
            check()
    wp.synchronize_device(device)
    with wp.ScopedDevice(device):
        profiler(True)
        t0 = time.perf_counter()
        window()
        wp.synchronize_device(device)
        t = time.perf_counter() - t0
        profiler(False)
    print(f"{args.case}: the profiled window took {1e3 * t:.3f} ms ({device}, {getattr(device, 'name', '')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
