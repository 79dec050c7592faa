"""What a run is made of, each checked before any work: the scene, its size, the device, the
solver, the time step and the number of steps."""

from __future__ import annotations

import difflib
import inspect
import math
import os
import sys
from pathlib import Path

from ..errors import InstabilityError, SceneError
from ..quiet import silenced_stderr

__all__ = ["MAX_STEPS", "resolve_scene", "is_scene_file", "check_size", "build", "check_device", "make_solver",
           "check_dt", "scene_dt_name", "step_count", "preflight", "check_spawn", "quiet_rerun"]

#: Most steps one run may take: simulated time (a float64 sum of steps) stops advancing near 2**53 steps.
MAX_STEPS = 2**52


def is_scene_file(spec: str) -> bool:
    return spec.lower().endswith(".toml") or os.path.sep in spec or Path(spec).is_file()


def resolve_scene(spec: str):
    """A built-in scene by name (case and ``_``/``-`` do not matter), or a scene file (``*.toml`` or an
    existing file). An unknown name is refused with the closest names (``did you mean ...``)."""
    from ..scenes import available_scenes, get_scene

    spec = str(spec)
    if is_scene_file(spec):
        from ..scenefile import load_scene

        return load_scene(spec)
    scenes = available_scenes()
    key = spec.strip().lower().replace("_", "-")
    for name in scenes:
        if name.lower() == key:
            return get_scene(name)
    near = difflib.get_close_matches(key, list(scenes), n=2, cutoff=0.6)
    hint = f"did you mean {' or '.join(repr(n) for n in near)}? " if near else ""
    raise SceneError(f"unknown scene {spec!r} ({hint}built-in scenes: {', '.join(scenes)}; "
                     f"or give a .toml scene file)")


def _smallest_size(scene, seed: int) -> int:
    """The smallest ``--size`` the scene builds as asked (smaller ones are clamped up by the scene)."""
    minimum = getattr(scene, "min_size", None)
    if minimum is not None:
        return int(minimum)
    # The scene does not say: clamping shows as the same particle count at two sizes in a row.
    count = [scene.builder(s, seed).particle_count for s in range(1, 3)]
    size = 1
    while size < 32 and count[-2] == count[-1]:
        size += 1
        count.append(scene.builder(size + 1, seed).particle_count)
    return size


def check_size(scene, size: int | None, seed: int) -> None:
    if size is None:
        return
    if not scene.sized:
        raise SceneError(f"--size applies to built-in scenes; {scene.source} is a scene file")
    if size < 32:
        smallest = _smallest_size(scene, seed)
        if size < smallest:
            what = f" {scene.size_help}" if scene.size_help else ""
            raise SceneError(f"--size {size} is too small for {scene.name}: the smallest is --size {smallest}{what}")


def check_seed(scene, seed: int, what: str = "--seed") -> None:
    """Refuses a seed given to a scene without randomness (rope, hanging-cloth, stiff-cloth, a scene file
    without ``random`` tables), which builds the same at any seed: the option would change nothing
    (:meth:`Scene.has_randomness`)."""
    try:
        random = scene.has_randomness()
    except SceneError:
        return  # (the run's own build says what is wrong)
    if not random:
        raise SceneError(f"{what} {seed}: the scene {scene.name} has no randomness (it is the same at any seed)")


def build(scene, size, seed, device, precision):
    """The scene's system; a size too large for memory or for NumPy is one SceneError."""
    where = f"{scene.name}" + (f" at --size {size}" if size is not None else "")
    try:
        builder = scene.builder(size, seed)
        return builder.build(device=device, precision=precision)
    except SceneError as e:
        if size is None:
            raise
        raise SceneError(f"{where}: {e}") from None
    except MemoryError as e:
        detail = f": {e}" if str(e) else ""
        raise SceneError(f"{where} does not fit in memory{detail} (try a smaller --size)") from None
    except (OverflowError, ValueError) as e:  # NumPy: "Maximum allowed size exceeded", "array is too big"
        if size is None:
            raise
        raise SceneError(f"{where} is too large to build ({e}); try a smaller --size") from None


def check_device(name: str, verbose: bool, what: str = "--device") -> None:
    """Refuses a device that is not there in one line, before Warp looks it up (and prints its own errors);
    ``what`` names where it came from (the option, or a file's key)."""
    import warp as wp

    text = str(name).strip()
    kind, _, index = text.partition(":")
    if kind == "cuda":
        if not wp.is_cuda_available():
            raise SceneError(f"{what} {text}: no CUDA device is available on this machine (use --device cpu)")
        count = wp.get_cuda_device_count()
        if index and (not index.isdigit() or int(index) >= count):
            raise SceneError(f"{what} {text}: no such CUDA device (this machine has cuda:0 .. cuda:{count - 1})")
    elif text != "cpu":
        raise SceneError(f"{what} {text!r} is not a device: use cpu, cuda or cuda:N")
    from ..precision import resolve_device

    if verbose:
        resolve_device(text)
    else:
        with silenced_stderr():
            resolve_device(text)


def _tolerant_solvers() -> list[str]:
    """CLI names of the solvers that take ``rtol`` and ``atol`` (the adaptive ones)."""
    from ..solvers import SOLVERS

    return [name for name, cls in SOLVERS.items() if "rtol" in inspect.signature(cls).parameters]


def _implicit_solvers() -> list[str]:
    """CLI names of the implicit solvers (the ones with a preconditioned linear solve)."""
    from ..solvers import SOLVERS, ImplicitEuler

    return [name for name, cls in SOLVERS.items() if issubclass(cls, ImplicitEuler)]


def make_solver(name: str, rtol: float | None, atol: float | None, scene=None, preconditioner: str | None = None):
    """The solver by CLI name with the tolerances given (``--rtol``/``--atol``) and the implicit
    solve's preconditioner (``--preconditioner``: implicit solvers only); a scene's own
    ``solver_options`` (a scene file's rtol, atol) when it runs the scene's own solver."""
    from ..solvers import SOLVERS
    from ..solvers import make_solver as make

    key = str(name).strip().lower().replace("_", "-")
    if key not in SOLVERS:
        near = difflib.get_close_matches(key, list(SOLVERS), n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise SceneError(f"unknown solver {name!r} ({hint}choose from: {', '.join(SOLVERS)})")
    given = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
    takes = inspect.signature(SOLVERS[key]).parameters
    for option in given:
        if option not in takes:
            raise SceneError(f"--{option} applies to the adaptive solvers ({', '.join(_tolerant_solvers())}); "
                             f"{key} takes fixed steps and has no tolerance")
    if preconditioner is not None:
        implicit = _implicit_solvers()
        if key not in implicit:
            asked = "" if scene is None or key != scene.solver else f" (the scene's solver; add --solver {implicit[0]})"
            raise SceneError(f"--preconditioner applies to the implicit solvers ({', '.join(implicit)}); "
                             f"{key} has no linear solve{asked}")
        given["preconditioner"] = preconditioner
    own = scene is not None and key == scene.solver
    options = dict(scene.solver_options) if own else {}
    options.update(given)
    return make(key, **options)


def check_dt(dt: float, precision, what: str = "--dt") -> None:
    """Refuses a step that the precision cannot hold (below its smallest normal number or above its
    range), naming it as ``what`` (the option, or where the step came from)."""
    from .. import validate

    validate.step_in_range(dt, precision, what)


def scene_dt_name(scene) -> str:
    """Where a step that no ``--dt`` gave comes from, for messages: a scene file's ``[scene].dt``."""
    return f"{Path(str(scene.source)).name}: [scene].dt" if not scene.sized else f"{scene.name}'s dt"


def step_count(args, scene, dt: float, *, final: bool = True) -> int:
    """Steps to take: ``--steps``, else ``--duration`` (or the scene's) over dt; at most MAX_STEPS; with
    ``final`` (dt is the run's, not a guess before the chooser's), a duration under half a step is refused."""
    if args.steps is not None:
        steps, asked = args.steps, f"--steps {args.steps}"
    elif args.duration is None and scene.steps is not None:
        steps, asked = int(scene.steps), f"the scene's {scene.steps} steps"
    else:
        duration = args.duration if args.duration is not None else scene.duration
        ratio = duration / dt
        asked = f"{duration:g} s at dt = {dt:g} s"
        if not math.isfinite(ratio) or ratio > MAX_STEPS:
            raise SceneError(f"{asked} would take {ratio:.3g} steps; at most 2^52 = {MAX_STEPS:.3g} "
                             f"(simulated time stops advancing beyond that)")
        if final and ratio < 0.5:  # (it ran one step: dt simulated, 1e296 times the 1e-300 s asked, in the summary alone)
            source = "--duration" if args.duration is not None else "the scene's duration"
            raise SceneError(f"{source} {duration:g} s is under half a step (dt = {dt:g} s): a run takes whole "
                             f"steps; give a duration of at least {dt:g} s or a smaller --dt")
        steps = max(1, round(ratio))
    if steps > MAX_STEPS:
        raise SceneError(f"{asked}: at most 2^52 = {MAX_STEPS:.3g} steps (simulated time stops advancing "
                         f"beyond that)")
    return steps


def preflight(system, solver, dt: float, *, check: bool) -> None:
    """The system's stability check before anything is recorded (``--no-stability-check`` opts out)."""
    system.check_stability = check
    if not check:
        return
    api = "(or set system.check_stability = False to run anyway)"
    try:
        system.preflight(solver, dt)
    except InstabilityError as e:
        text = str(e).replace(api, "") if api in str(e) else str(e)
        raise InstabilityError(f"{text.rstrip()} (or --no-stability-check to run anyway)", step=e.step, time=e.time,
                               particle=e.particle) from None
    except SceneError as e:  # (a particle too far from the origin for its step)
        if api not in str(e):
            raise
        raise SceneError(str(e).replace(api, "(or --no-stability-check to run anyway)")) from None


def check_spawn() -> None:
    """``--spawn`` fails at once without a display or without the viewer program (not after minutes)."""
    import shutil

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SceneError("--spawn needs a display (DISPLAY and WAYLAND_DISPLAY are not set): record with "
                         "--out FILE.rrd and open it with 'rerun FILE.rrd' where there is one, or --connect URL")
    if shutil.which("rerun") is None:
        raise SceneError("--spawn: the Rerun viewer 'rerun' is not on PATH (it comes with rerun-sdk: "
                         "activate the environment that has it)")


def quiet_rerun(verbose: bool) -> None:
    """Keeps Rerun's own log lines (Rust, with colour codes) off the terminal unless ``verbose``
    (which shows its warnings and errors, or what RUST_LOG asks for).

    Rerun reads RUST_LOG when it is first imported; so does a viewer that ``--spawn`` starts.
    """
    if verbose:
        os.environ.setdefault("RUST_LOG", "warn")
    else:
        os.environ["RUST_LOG"] = "off"
