"""Built-in scenes: a registry of name -> :class:`Scene` (a builder function plus its run defaults).

    from particledyn.scenes import choose, get_scene
    scene = get_scene("hanging-cloth")                  # case-insensitive; "did you mean" on a typo
    system = scene.builder(size=64).build(device="cpu")
    choice = choose(scene, system)                      # SceneChoice(solver, dt, reason)
    system.run(choice.solver, choice.dt, round(scene.duration / choice.dt))

Each built-in scene is sized by one integer (``--size N`` on the command line) that only sets the
resolution: the object's size [m], mass [kg], stiffness, damping ratio and drag rate are fixed
(:mod:`particledyn.scenes.material` says how the spring constants follow), so a larger size is a
finer model of the same object, for a laptop (the default size) or a GPU (a large size).

The modules, named by what they hold: :mod:`.cloth` (hanging cloth, and the square cloth the
cloth scenes share), :mod:`.rope`, :mod:`.network` (the random spring network, ``knn_pairs``),
:mod:`.contact` (cloth-drop, bouncing-balls), :mod:`.stiff` (the stiff cloth), :mod:`.drape` (the drape over a
sphere and a table, the napkin from a shipped mesh file), :mod:`.material` (the spring constants of a fixed
material at any resolution).

Choosing the solver and step (the API that the command line calls, after building the system):

- :func:`choose` ``(scene, system, solver=None, dt=None, *, duration=None, steps=None,
  options=None) -> SceneChoice``: ``SceneChoice.solver`` is a solver object,
  ``SceneChoice.dt`` the step [s], ``SceneChoice.reason`` one human-readable line saying why the
  choice differs from the scene's defaults (print it in the run summary), or None when it does
  not. Pass the user's ``--solver`` (a CLI name, made with ``options`` such as ``{"rtol": ...}``)
  and ``--dt`` (or None), ``duration`` when ``--duration`` is given and ``steps`` when
  ``--steps`` is.
  With no ``solver`` the scene's default solver runs at the scene's dt, reduced to 0.8 of its
  estimated stable step (:func:`default_dt`); where that step would be tiny and implicit Euler
  at (up to) one step per frame does the duration in 10x fewer steps and less work (e.g.
  ``hanging-cloth --size 512``: verlet 630,000 steps of 3.2 us, implicit Euler 594 of 3.4 ms),
  implicit Euler runs instead. A named ``solver`` is kept, at the scene's dt capped the same
  way, except: implicit Euler named for a scene of explicit steps takes its own large steps
  (:func:`implicit_step`: with colliders, omega_max dt <= :data:`IMPLICIT_CONTACT_OMEGA_DT`), and
  on scenes without colliders (which respond once per step) an adaptive solver (rk45) stops once
  per frame (its error control sets its internal steps). A
  given ``dt`` is kept as it is (the stepper's pre-flight check refuses an unstable one).
  Scene files (``scene.sized`` False) keep their own solver and dt.
- Refusals, before the first step, as :class:`~particledyn.SceneError`: a solver that cannot be
  stable at any dt on the scene (:func:`check_solver`: explicit Euler or midpoint on undamped
  springs, ``system.max_stable_dt(solver) == 0``), and one whose stable step would take more
  derivative evaluations than :func:`evaluation_budget` allows for the duration (about a minute
  on a CPU: explicit Euler on the rope, stable below 5.5e-8 s); both messages name the solvers
  that can run the scene.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import validate
from ..builder import Builder
from ..errors import SceneError
from . import cloth, contact, network, rope, stiff
from . import drape as shape_scenes
from .material import check_size

__all__ = ["Scene", "SceneChoice", "SCENES", "register", "get_scene", "available_scenes", "default_dt",
           "default_every", "choose", "check_solver", "runnable_solvers", "implicit_step", "FRAME_DT",
           "IMPLICIT_OMEGA_DT", "IMPLICIT_CONTACT_OMEGA_DT", "CG_ITERATIONS_PER_OMEGA_DT", "MULTIGRID_CG_ITERATIONS",
           "MULTIGRID_EVALUATIONS_PER_ITERATION", "MULTIGRID_TRANSLATIONS_SIDE", "MULTIGRID_TRANSLATIONS_GROWTH",
           "MULTIGRID_TRANSLATIONS_EVALUATIONS_PER_ITERATION", "MAX_EVALUATIONS", "evaluation_budget", "implicit_cost",
           "multigrid_cost"]

#: The step [s] of a solver that runs one step per frame (60 frames per simulated second).
FRAME_DT = 1.0 / 60.0

#: Most omega_max * dt that :func:`choose` gives implicit Euler when it picks it instead of the
#: scene's solver. Its CG iterations per step grow about as 3 omega_max dt (measured on the hanging
#: cloth, 64 to 256 per side), and a float32 solve to the default tolerance can stall short of it
#: beyond (hanging-cloth 256: converges at omega_max dt = 200, stalls at 1e-6 from 400 on).
IMPLICIT_OMEGA_DT = 200.0

#: Where a scene has colliders, :func:`choose` keeps implicit Euler's omega_max dt at most this: the
#: colliders' contact force is explicit in the solve (in f0, not in its matrix) and their response
#: projects after it, which beyond this puts energy into a cloth lying on them (the drape at 48 per side,
#: dt = 2.5, 5 and 10 ms: omega_max dt = 15.5, 31, 62, kinetic energy above the potential energy
#: released by up to 0, 0.18 and 1.0 J; at 24 per side none at 31, 0.7 J at 52).
IMPLICIT_CONTACT_OMEGA_DT = 15.0

#: Implicit Euler's CG iterations per unit of omega_max dt with the block-Jacobi preconditioner, for
#: :func:`choose`'s work estimate.
CG_ITERATIONS_PER_OMEGA_DT = 3.0

#: CG iterations per step with the multigrid preconditioner (nearly flat in size and in omega_max dt:
#: with the rigid-body modes the hanging cloth's 2 s from rest take 14.1, 16.8 and 18.6 on average at
#: 64, 128 and 256 per side, one step per frame, float32), and the cost of one such iteration (the
#: matrix-free product, a V-cycle with 6x6 coarse blocks, a share of the step's refresh) in derivative
#: evaluations (with translations only, 3x3 coarse blocks: on the CPU 30 ms against a 13 ms Verlet
#: step at 256 x 256; the 6x6 blocks and the refresh make it about 4).
MULTIGRID_CG_ITERATIONS = 20.0
MULTIGRID_EVALUATIONS_PER_ITERATION = 4.0

#: With translations only (``near_null="translations"``, 3x3 coarse blocks: what "auto" takes on CUDA
#: in float32 where the refresh's products are float32) the iterations grow with the cloth's side:
#: about :data:`MULTIGRID_CG_ITERATIONS` (side / 256)^0.9 beyond 256 per side (the hanging cloth's
#: motion from rest on an H100, float32, omega_max dt = 200: ~21, ~36 and ~70 a step at 256, 512 and
#: 1024), each ~2.5 evaluations (CPU, 256 x 256: 30 ms against a 13 ms Verlet step).
MULTIGRID_TRANSLATIONS_SIDE = 256.0
MULTIGRID_TRANSLATIONS_GROWTH = 0.9
MULTIGRID_TRANSLATIONS_EVALUATIONS_PER_ITERATION = 2.5

#: Most derivative evaluations (steps x ``solver.evals_per_step``) that :func:`choose` lets a run
#: take, by device kind: about a minute on a laptop CPU, far more on a GPU's fast path. Beyond,
#: it refuses and names the solvers that can (explicit Euler on the rope, stable only below
#: 5.5e-8 s, would take 6.8e7 steps; midpoint 95,000 steps of two evaluations, 212 s on a
#: loaded 2-core CPU).
MAX_EVALUATIONS = {"cpu": 100_000, "cuda": 10_000_000}


def evaluation_budget(system) -> int:
    """:data:`MAX_EVALUATIONS` for the device that ``system`` runs on."""
    return MAX_EVALUATIONS["cpu" if str(system.device).startswith("cpu") else "cuda"]


def _evaluations(solver, duration: float, dt: float) -> int:
    return max(1, round(duration / dt)) * solver.evals_per_step


@dataclass(frozen=True)
class Scene:
    """A scene and the settings it runs with by default.

    Attributes:
        name: CLI name, e.g. ``"hanging-cloth"``.
        description: One line for ``particledyn scenes``.
        build: The builder function, ``(size, seed) -> Builder``.
        solver: Default solver (CLI name).
        dt: Default time step [s] at the default size; a larger size may need a smaller one
            (see :func:`default_dt` and :func:`choose`).
        duration: Default simulated time [s].
        size: Default size (what it counts is told by ``size_help``).
        size_help: What ``size`` counts, e.g. ``"particles per side"``.
        min_size: Smallest size the scene can be built at (a smaller one is refused).
        body: Name of the body in recordings (entities under ``/world/<body>/``).
        every: Steps between recorded frames; None for about 60 frames per simulated second.
        sized: False for scenes that ignore ``size`` (scene files).
        steps: Default number of steps (overrides ``duration`` when set).
        seed: Default random seed.
        source: Where the scene comes from ("built-in" or a file name).
        solver_options: Options of the default solver, for ``make_solver(solver, **solver_options)``
            (a scene file's ``rtol`` and ``atol``); they apply to the scene's own solver only.
    """

    name: str
    description: str
    build: Callable[[int, int], Builder]
    solver: str = "verlet"
    dt: float = 1.0e-3
    duration: float = 2.0
    size: int = 16
    size_help: str = ""
    min_size: int = 1
    body: str = "body"
    every: int | None = None
    sized: bool = True
    steps: int | None = None
    seed: int = 0
    source: str = field(default="built-in", compare=False)
    solver_options: dict = field(default_factory=dict, compare=False)

    def builder(self, size: int | None = None, seed: int = 0) -> Builder:
        """Returns a fresh :class:`~particledyn.Builder` holding the scene at ``size`` (None: the default).

        Raises:
            SceneError: ``size`` is not an integer >= ``min_size``.
        """
        if size is None or not self.sized:
            size = self.size
        else:
            size = check_size(size, self.min_size, self.size_help or "size", f"scene {self.name!r}")
        # (int() built seed 1.5, True and "1" as seed 1, in silence; -1 was NumPy's ValueError)
        seed = validate.count(seed, f"scene {self.name!r}: seed")
        return self.build(int(size), seed)

    def has_randomness(self) -> bool:
        """Whether the seed changes the scene: its particles' positions, velocities or masses differ
        between two seeds at the smallest size (the arrays only, no system). False for rope,
        hanging-cloth, stiff-cloth and a scene file without ``random`` tables."""
        size = self.min_size if self.sized else None
        a, b = (self.builder(size, s) for s in (self.seed, self.seed ^ 1))

        def arrays(builder) -> list:
            return [np.asarray(v, dtype=np.float64).reshape(-1) for name in ("_pos", "_vel", "_mass")
                    for v in getattr(builder, name)]

        first, second = arrays(a), arrays(b)
        return len(first) != len(second) or not all(np.array_equal(u, v) for u, v in zip(first, second))

    def make_solver(self):
        """A new solver object of the scene's default kind (``solver``), with default options."""
        from ..solvers import make_solver

        return make_solver(self.solver)


@dataclass(frozen=True)
class SceneChoice:
    """The solver and step that a scene runs with (what :func:`choose` returns).

    Attributes:
        solver: The solver object.
        dt: Time step [s].
        reason: Why this differs from the scene's defaults, one line for the run summary; None
            when the scene's own solver and dt (or the caller's) are used unchanged.
        preconditioner, iterations: For an implicit solver, its preconditioner at ``dt`` and the
            CG iterations per step :func:`implicit_cost` predicts; None otherwise.
    """

    solver: object
    dt: float
    reason: str | None = None
    #: The implicit solve's preconditioner at this dt ("multigrid" or "jacobi"), None for other solvers.
    preconditioner: str | None = None
    #: Predicted CG iterations per step (implicit solvers), None for other solvers.
    iterations: float | None = None


#: Registered scenes by name.
SCENES: dict[str, Scene] = {}


def register(scene: Scene) -> Scene:
    """Adds ``scene`` to the registry (replacing one of the same name); returns it."""
    SCENES[scene.name] = scene
    return scene


def available_scenes() -> dict[str, Scene]:
    """The registered scenes, by name (every one can be built)."""
    return dict(SCENES)


def get_scene(name: str) -> Scene:
    """Returns the built-in scene ``name`` (case-insensitive; ``_`` for ``-`` accepted).

    Raises:
        SceneError: No such scene; the message suggests the nearest name and lists them all.
    """
    key = str(name).strip().lower().replace("_", "-")
    by_key = {n.lower(): s for n, s in SCENES.items()}
    if key in by_key:
        return by_key[key]
    near = difflib.get_close_matches(key, list(by_key), n=1)
    hint = f"did you mean {by_key[near[0]].name!r}? " if near else ""
    raise SceneError(f"unknown scene {name!r} ({hint}built-in scenes: {', '.join(SCENES)}; "
                     f"or give a .toml scene file)")


def default_dt(scene: Scene, system, solver) -> float:
    """The scene's dt, reduced to 0.8 of the solver's estimated stable step
    (``system.max_stable_dt(solver)``) when that is smaller.

    Larger sizes of a scene have lighter particles and higher frequencies (omega_max grows with
    resolution), so a fixed dt that suits the default size would blow up at a large one.
    """
    limit = system.max_stable_dt(solver)
    if 0.0 < limit < math.inf:
        return min(scene.dt, 0.8 * limit)
    return scene.dt


def default_every(scene: Scene, dt: float) -> int:
    """Steps between recorded frames: the scene's ``every``, else about 60 frames per second."""
    if scene.every:
        return int(scene.every)
    return max(1, round(FRAME_DT / dt))


# --- choosing the solver and step -------------------------------------------------------------------


def runnable_solvers(scene: Scene, system, duration: float | None = None) -> list[str]:
    """CLI names of the solvers that can run ``scene`` (built as ``system``) for ``duration`` [s]
    (None: the scene's): stable at some dt, within :func:`evaluation_budget` at :func:`choose`'s dt."""
    from ..solvers import SOLVERS

    duration = scene.duration if duration is None else float(duration)
    budget = evaluation_budget(system)
    able = []
    for name, cls in SOLVERS.items():
        solver = cls()
        if (system.max_stable_dt(solver) > 0.0
                and _evaluations(solver, duration, _plan(scene, system, solver, True, duration).dt) <= budget):
            able.append(name)
    return able


def check_solver(scene: Scene, system, solver) -> float:
    """Refuses, before the first step, a solver that cannot be stable at any dt on the scene.

    Args:
        scene: The scene (for its name in the message).
        system: The scene, built.
        solver: A solver object.

    Returns:
        ``system.max_stable_dt(solver)`` [s] (> 0; inf when unconditionally stable).

    Raises:
        SceneError: The estimate is 0 (explicit Euler or midpoint on undamped oscillations:
            their stability regions hold no point of the imaginary axis); the message names the
            solvers that can run the scene.
    """
    limit = system.max_stable_dt(solver)
    if limit > 0.0:
        return limit
    raise SceneError(f"{scene.name}: {solver.name} cannot run this scene at any dt (its stability region "
                     f"misses the springs' oscillations, omega_max = {system.omega_max():.4g} rad/s, which "
                     f"too little damping leaves undamped); solvers that can: {', '.join(runnable_solvers(scene, system))}")


def _explicit_part_dt(system) -> float:
    """Largest safe implicit-Euler step [s] given the forces it treats explicitly (no Jacobian).

    Implicit Euler keeps forces without a Jacobian (angle springs, fields) in its right-hand
    side, where they step as in symplectic Euler: stable for (omega h / 2)^2 + c h / 2 < 1 on
    their own stiffness and damping bounds. (``system.max_stable_dt`` reports inf for implicit
    Euler whatever these forces are.) Returns 0.8 of that.
    """
    from ..solvers.stability import symplectic_max_stable_dt

    free = ~system.nailed
    explicit = [f for f in system.forces if not f.has_jacobian]
    if not explicit or not free.any():
        return math.inf
    bounds = []
    for method in ("stiffness_bound", "damping_bound"):
        total = np.zeros(system.particle_count)
        for force in explicit:
            b = getattr(force, method)(system)
            if b is not None:
                total += b
        bounds.append(float(np.max(total[free] / system.masses[free])))
    return 0.8 * symplectic_max_stable_dt(2.0, math.sqrt(2.0 * bounds[0]), bounds[1], 2.0)


_EXPLICIT_PART = "0.8 of the stable step of the forces it treats explicitly"


def _multigrid_at(system, dt: float, solver=None) -> bool:
    """Whether implicit Euler (``solver``, or a default one) runs the multigrid solve at ``dt``."""
    from ..solvers import ImplicitEuler

    solver = solver if isinstance(solver, ImplicitEuler) else ImplicitEuler()
    try:
        return solver.uses_multigrid(system, dt)
    except SceneError:
        return False


def multigrid_cost(system) -> tuple[str, float, float]:
    """(near-null modes, CG iterations per step, derivative evaluations per iteration) that
    :func:`choose` predicts for the multigrid-preconditioned solve of ``system``, by the near-null
    modes its hierarchy will take there (``multigrid.OPTIONS``, "auto" resolved for the system's device
    and precision): the rigid-body modes :data:`MULTIGRID_CG_ITERATIONS` of
    :data:`MULTIGRID_EVALUATIONS_PER_ITERATION`; translations more as the cloth is finer
    (:data:`MULTIGRID_TRANSLATIONS_GROWTH`), each cheaper."""
    from ..solvers.multigrid import planned_near_null

    near_null = planned_near_null(system)
    if near_null == "rigid":
        return near_null, MULTIGRID_CG_ITERATIONS, MULTIGRID_EVALUATIONS_PER_ITERATION
    side = math.sqrt(max(1, system.particle_count))
    growth = max(1.0, side / MULTIGRID_TRANSLATIONS_SIDE) ** MULTIGRID_TRANSLATIONS_GROWTH
    return near_null, MULTIGRID_CG_ITERATIONS * growth, MULTIGRID_TRANSLATIONS_EVALUATIONS_PER_ITERATION


def implicit_cost(system, dt: float, solver=None) -> tuple[str, float, float]:
    """(preconditioner, CG iterations per step, derivative evaluations per step) that :func:`choose`
    predicts for implicit Euler (``solver``, or a default one) at ``dt``: block Jacobi's
    :data:`CG_ITERATIONS_PER_OMEGA_DT` omega_max dt iterations of about one evaluation each, or the
    multigrid's (:func:`multigrid_cost`: by the near-null modes it takes on this device and precision)."""
    if _multigrid_at(system, dt, solver):
        _, iterations, each = multigrid_cost(system)
        return "multigrid", iterations, 1.0 + iterations * each
    iterations = CG_ITERATIONS_PER_OMEGA_DT * system.omega_max() * dt
    return "jacobi", iterations, 1.0 + iterations


def _preconditioner_words(system, preconditioner: str) -> str:
    """"block Jacobi", or the multigrid and its near-null modes ("multigrid of the rigid-body modes")."""
    if preconditioner != "multigrid":
        return "block Jacobi" if preconditioner == "jacobi" else preconditioner
    near_null = multigrid_cost(system)[0]
    return f"multigrid of the {'rigid-body modes' if near_null == 'rigid' else 'translations'}"


def implicit_step(system, solver=None) -> tuple[float, str]:
    """The step [s] that :func:`choose` gives implicit Euler (``solver``, or a default one, whose
    ``preconditioner`` decides which bound applies) on ``system``, and what bounds it.

    A frame (:data:`FRAME_DT`), or less where the forces it treats explicitly need less, where the
    scene has colliders and omega_max dt would pass :data:`IMPLICIT_CONTACT_OMEGA_DT`, or, where
    the solve is preconditioned by block Jacobi (not the multigrid), where omega_max dt would pass
    :data:`IMPLICIT_OMEGA_DT` (the CG solve).

    Returns:
        (dt [s], a few words naming the bound).
    """
    w = system.omega_max()
    contact = (IMPLICIT_CONTACT_OMEGA_DT / w if w > 0.0 and system.colliders else math.inf,
               f"omega_max dt <= {IMPLICIT_CONTACT_OMEGA_DT:g}, for its colliders' contact")
    if _multigrid_at(system, FRAME_DT, solver):
        return min((FRAME_DT, "one step per frame"),
                   (_explicit_part_dt(system), _EXPLICIT_PART), contact)
    return min((FRAME_DT, "one step per frame"),
               (IMPLICIT_OMEGA_DT / w if w > 0.0 else math.inf,
                f"omega_max dt <= {IMPLICIT_OMEGA_DT:g}, for the CG solve to converge"),
               (_explicit_part_dt(system), _EXPLICIT_PART), contact)


def _plan(scene: Scene, system, solver, named: bool, duration: float, steps: int | None = None) -> SceneChoice:
    """:func:`choose` without the step budget (``solver`` a solver object, stable at some dt; ``steps``:
    the run's step count where the caller fixes it)."""
    choice = _plan_solver(scene, system, solver, named, duration, steps)
    from ..solvers import ImplicitEuler

    if isinstance(choice.solver, ImplicitEuler):
        preconditioner, iterations, _ = implicit_cost(system, choice.dt, choice.solver)
        return SceneChoice(choice.solver, choice.dt, choice.reason, preconditioner, iterations)
    return choice


def _plan_solver(scene: Scene, system, solver, named: bool, duration: float, steps: int | None) -> SceneChoice:
    from ..solvers import ImplicitEuler

    def count(dt):
        return steps if steps is not None else max(1, round(duration / dt))

    def span(dt):  # "N steps for T s", or of the fixed step count: "N steps, T s"
        if steps is not None:
            return f"{steps:,} steps, {steps * dt:.3g} s"
        return f"{count(dt):,} steps for {duration:g} s"

    if isinstance(solver, ImplicitEuler):
        if isinstance(scene.make_solver(), ImplicitEuler):  # the scene's own solver: the scene's dt, where stable
            step, bound = min((scene.dt, ""), (_explicit_part_dt(system), _EXPLICIT_PART))
        else:  # named for a scene of small explicit steps: the large steps it is for
            step, bound = implicit_step(system, solver)
        if not bound:
            return SceneChoice(solver, step)
        return SceneChoice(solver, step, f"dt = {step:.3g} s, not the scene's {scene.dt:g} s: {solver.name}, {bound} "
                                         f"({span(step)})")
    if solver.stability_limit == math.inf and not system.colliders and scene.dt < FRAME_DT:
        # adaptive (rk45): its error control sets the internal steps, the outer dt only how often
        # it stops (colliders respond once per outer step, so scenes with colliders keep their dt)
        return SceneChoice(solver, FRAME_DT, f"dt = {FRAME_DT:.3g} s, not the scene's {scene.dt:g} s: {solver.name} "
                                             f"chooses its own internal steps; one outer step per frame")
    step = default_dt(scene, system, solver)
    if step >= scene.dt:
        return SceneChoice(solver, step)
    limit = system.max_stable_dt(solver)
    if not named and steps is None:  # (a fixed step count fixes the work: no switch for less of it)
        h, bound = implicit_step(system)
        preconditioner, iterations, per_step = implicit_cost(system, h)
        work = count(h) * per_step
        explicit = count(step) * solver.evals_per_step
        over = explicit > evaluation_budget(system) >= count(h)  # only implicit Euler finishes in time
        if h >= 10.0 * step and (work < explicit or over):
            return SceneChoice(ImplicitEuler(), h,
                               f"{solver.name} is stable only below dt = {limit:.2g} s at this size "
                               f"({span(step)}); implicit-euler is stable at any step: "
                               f"{count(h):,} steps of {h:.3g} s ({bound}; CG preconditioned by "
                               f"{_preconditioner_words(system, preconditioner)}, about {iterations:.0f} iterations "
                               f"a step), "
                               + (f"about {explicit / work:.1f}x less work" if work < explicit else
                                  f"within the {evaluation_budget(system):,}-step budget on {system.device}"),
                               preconditioner, iterations)
    return SceneChoice(solver, step, f"dt = {step:.3g} s, not the scene's {scene.dt:g} s: 0.8 of {solver.name}'s "
                                     f"estimated stable step at this size ({span(step)})")


def choose(scene: Scene, system, solver=None, dt: float | None = None, *, duration: float | None = None,
           steps: int | None = None, options: dict | None = None) -> SceneChoice:
    """The solver and step to run ``scene`` with, and why when they are not the scene's defaults.

    With no ``solver`` and no ``dt``, a sized scene runs its default solver at
    :func:`default_dt`, unless implicit Euler at :func:`implicit_step` takes at least 10 times
    fewer steps *and* less estimated work (or is the one that stays within the
    :func:`evaluation_budget`): an explicit step costs ``evals_per_step``
    derivative evaluations, an implicit one what :func:`implicit_cost` predicts for its
    preconditioner: with block Jacobi 1 + :data:`CG_ITERATIONS_PER_OMEGA_DT` omega_max dt (its CG
    iterations, each about one evaluation's work; both grow as omega_max per simulated second), with
    the multigrid (large stiff scenes) a nearly constant :data:`MULTIGRID_CG_ITERATIONS` of
    :data:`MULTIGRID_EVALUATIONS_PER_ITERATION` each, at one step per frame. So implicit Euler wins
    where damping, not oscillation, limits the explicit step (fine cloths: the damping rate grows as
    size^2, omega_max as size). A choice that would take more than :func:`evaluation_budget`
    derivative evaluations is refused (unless ``steps`` is fixed: the caller then fixes the work, and
    the solver is not switched for less of it; the reasons count the given steps).

    Args:
        scene: The scene.
        system: The scene built (at the size and precision it will run at).
        solver: A CLI solver name, a solver object, or None for the scene's choice.
        dt: Time step [s], or None for the default.
        duration: Simulated time [s] the run will cover (None: ``scene.duration``), for the step
            counts in ``reason`` and the step budget.
        steps: The number of steps the run will take, where the caller fixes it (no step budget then).
        options: Keyword options for :func:`~particledyn.make_solver` when ``solver`` is a name.

    Returns:
        A :class:`SceneChoice`; its ``reason`` is None when the scene's solver and dt (or the
        caller's) are used as they are.

    Raises:
        SceneError: The solver cannot be stable at any dt on this scene (:func:`check_solver`),
            is unknown, or would need more than :func:`evaluation_budget` evaluations.
    """
    from ..solvers import make_solver

    named = solver is not None
    if solver is None:
        solver = scene.make_solver()
    elif isinstance(solver, str):
        solver = make_solver(solver, **(options or {}))
    check_solver(scene, system, solver)
    if dt is not None or not scene.sized:
        return SceneChoice(solver, float(scene.dt if dt is None else dt))
    duration = scene.duration if duration is None else validate.finite(duration, "choose: duration")
    if not duration > 0.0:
        raise SceneError(f"choose: duration must be > 0 s, got {duration!r}")
    if steps is not None:
        steps = validate.count(steps, "choose: steps")
    try:
        choice = _plan(scene, system, solver, named, duration, steps)
        evaluations, budget = _evaluations(choice.solver, duration, choice.dt), evaluation_budget(system)
    except OverflowError:  # duration / dt beyond any float: no step count to speak of
        raise SceneError(f"choose: duration {duration:g} s is beyond any number of steps of {scene.name}") from None
    if steps is not None or evaluations <= budget:  # a fixed step count: the caller's work, no budget
        return choice
    able = runnable_solvers(scene, system, duration)
    fits = budget // choice.solver.evals_per_step  # steps within the budget, and the time they cover
    limit = system.max_stable_dt(choice.solver)
    stable = f" below {_floor3(limit):.3g} s (stable)" if 0.0 < limit < math.inf else ""
    raise SceneError(f"{scene.name}: {choice.solver.name} would take {max(1, round(duration / choice.dt)):,} steps of "
                     f"{choice.dt:.2g} s for {duration:g} s, {evaluations:,} evaluations (its estimated stable step "
                     f"here is {system.max_stable_dt(choice.solver):.2g} s; the limit on {system.device} is "
                     f"{budget:,}); solvers that can do it in fewer: {', '.join(able) or 'none'}; or give a "
                     f"dt{stable} (kept as given: the run takes duration / dt steps), a step count (run as many "
                     f"steps as asked), or a duration of at most {_floor3(fits * choice.dt):.3g} s ({fits:,} steps)")


def _floor3(x: float) -> float:
    """x rounded down to 3 significant digits (a bound that its printed form still keeps)."""
    if not (x > 0.0 and math.isfinite(x)):
        return x
    e = math.floor(math.log10(x)) - 2
    return math.floor(x / 10.0 ** e) * 10.0 ** e


# The built-in scenes: name, description, builder, solver, dt [s], duration [s], size and (what size counts,
# the smallest size, the body's entity name in recordings).
_CLOTH = ("particles per side", 2, "cloth")
_BUILTINS = (
    ("hanging-cloth", "a square cloth pinned at two corners swings down under gravity",
     cloth.hanging_cloth, "verlet", 5.0e-4, 2.0, 20, _CLOTH),
    ("rope", "a rope of springs and angle springs, nailed at one end, falls and swings",
     rope.rope, "verlet", 5.0e-4, 3.0, 48, ("particles", 3, "rope")),
    ("spring-network", "a large random spring network (approximate k-nearest neighbours) hanging from its top layer",
     network.spring_network, "verlet", 5.0e-4, 2.0, 2000, ("particles", 2, "network")),
    ("cloth-drop", "a cloth dropped onto the floor beside a ramp: it lands on both and folds",
     contact.cloth_drop, "verlet", 5.0e-4, 2.0, 20, _CLOTH),
    ("bouncing-balls", "balls thrown about in a closed box of six planes, settling on the floor",
     contact.bouncing_balls, "verlet", 1.0e-3, 3.0, 64, ("balls", 1, "balls")),
    ("stiff-cloth", "a very stiff cloth (stretch modulus 6250 N/m) pinned at two corners, one "
     "implicit Euler step per frame", stiff.stiff_cloth, "implicit-euler", FRAME_DT, 2.0, 16, _CLOTH),
    ("drape", "a cloth falls onto a sphere on a table and slides off the table's edge (friction)",
     shape_scenes.drape, "symplectic-euler", 4.0e-4, 3.0, 24, _CLOTH),
    ("napkin", "a round napkin (a cloth from a mesh file) drops onto a ball (a mesh collider)",
     shape_scenes.napkin, "symplectic-euler", 5.0e-4, 2.5, 1,
     ("1 only (the mesh file sets the resolution)", 1, "cloth")),
)


def _register_builtins() -> None:
    for name, description, build, solver, dt, duration, size, (size_help, min_size, body) in _BUILTINS:
        register(Scene(name, description, build, solver=solver, dt=dt, duration=duration, size=size,
                       size_help=size_help, min_size=min_size, body=body))


_register_builtins()
