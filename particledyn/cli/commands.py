"""``particledyn scenes``, ``bench`` and ``interact``: their checks, then the library's own entry points."""

from __future__ import annotations

import math

from ..errors import SceneError
from ..quiet import init_warp
from .inputs import check_device, make_solver
from .paths import check_output_folder

__all__ = ["cmd_scenes", "cmd_bench", "cmd_interact"]


def cmd_scenes(args) -> int:
    from ..scenes import available_scenes

    scenes = available_scenes()
    width = max(len(name) for name in scenes)
    for name, scene in scenes.items():
        print(f"{name:<{width}}  {scene.description} [--size: {scene.size_help}, default {scene.size}; "
              f"{scene.solver}]")
    return 0


#: Bench options and their smallest sensible values (checked before any work).
_BENCH_MINIMA = {"repeats": 1, "steps": 1, "size": 2, "sizes": 2, "levels": 1, "max_steps": 1, "bisections": 0,
                 "watchdog_every": 0}
_BENCH_POSITIVE = ("stiffness", "duration", "dt0", "stiffnesses")


def check_bench_args(args) -> None:
    for name, least in _BENCH_MINIMA.items():
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and v < least:
                raise SceneError(f"bench --{name.replace('_', '-')} must be >= {least}, got {v}")
        if isinstance(value, list) and not value:
            raise SceneError(f"bench --{name.replace('_', '-')} is empty")
    for name in _BENCH_POSITIVE:
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SceneError(f"bench --{name.replace('_', '-')} must be finite and > 0, got {v}")
    if getattr(args, "solvers", None) is not None:
        for s in args.solvers:
            make_solver(s, None, None)
    if getattr(args, "out", None) is not None:
        # (the accuracy bench's per-problem plots, accuracy_<problem>.png, are checked by bench.run, which
        # knows the problems, before any work too)
        files = ["accuracy.csv", "accuracy.json", "accuracy.md"] if args.kind == "accuracy" else [f"{args.kind}.csv"]
        check_output_folder(args.out, files, force=getattr(args, "force", False))


def cmd_bench(args) -> int:
    from .. import bench

    check_bench_args(args)
    init_warp(args.verbose)
    check_device(args.device, args.verbose)
    return bench.run(args)


def cmd_interact(args, signals=None) -> int:
    from ..webapp import serve

    if make_solver(args.solver, None, None).name == "bdf2":  # (it ran backward Euler, under bdf2's name)
        raise SceneError(f"interact --solver {args.solver}: the sandbox's floor is a collider, and in a scene with "
                         "colliders every bdf2 step is a backward Euler step: use --solver implicit-euler")
    init_warp(args.verbose)
    check_device(args.device, args.verbose)
    global served
    served = True
    return serve(port=args.port, device=args.device, precision=args.precision, solver=args.solver,
                 duration=args.duration, max_frames=args.max_frames, open_browser=args.open,
                 check=None if signals is None else signals.check)


#: Whether this process served ``interact`` (the program then leaves without Python's slow teardown).
served = False
