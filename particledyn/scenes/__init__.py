"""Built-in scenes: a registry of name -> :class:`Scene` (a builder plus its default run settings).

    from particledyn.scenes import get_scene
    scene = get_scene("hanging-cloth")
    system = scene.builder(size=32, seed=0).build(device="cpu")

Each built-in scene is sized by one integer (``--size N`` on the command line), so that the same
scene serves a laptop (the default size) and a GPU (a large size). Scenes from other modules of
this package are imported only when they are built.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from dataclasses import dataclass, field
from typing import Callable

from ..builder import Builder
from ..errors import SceneError

__all__ = ["Scene", "SCENES", "register", "get_scene", "available_scenes", "default_dt", "default_every"]


@dataclass(frozen=True)
class Scene:
    """A scene and the settings it runs with by default.

    Attributes:
        name: CLI name, e.g. ``"hanging-cloth"``.
        description: One line for ``particledyn scenes``.
        build: ``(size, seed) -> Builder``, or ``"module:function"`` (a module of
            ``particledyn.scenes``) imported on first use.
        solver: Default solver (CLI name).
        dt: Default time step [s] at the default size; a larger size may need a smaller one
            (see :func:`default_dt`).
        duration: Default simulated time [s].
        size: Default size (what it counts is told by ``size_help``).
        size_help: What ``size`` counts, e.g. ``"particles per cloth side"``.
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
    build: Callable[[int, int], Builder] | str
    solver: str = "verlet"
    dt: float = 1.0e-3
    duration: float = 2.0
    size: int = 16
    size_help: str = ""
    body: str = "body"
    every: int | None = None
    sized: bool = True
    steps: int | None = None
    seed: int = 0
    source: str = field(default="built-in", compare=False)
    solver_options: dict = field(default_factory=dict, compare=False)

    def builder(self, size: int | None = None, seed: int = 0) -> Builder:
        """Returns a fresh :class:`~particledyn.Builder` holding the scene at ``size``."""
        size = self.size if size is None else int(size)
        if size < 1:
            raise SceneError(f"scene {self.name!r}: size must be >= 1, got {size}")
        return self._builder_fn()(size, int(seed))

    def available(self) -> bool:
        """False when the module providing the scene's builder is not installed."""
        if callable(self.build):
            return True
        module = self.build.split(":")[0]
        return importlib.util.find_spec(f"{__name__}.{module}") is not None

    def _builder_fn(self) -> Callable[[int, int], Builder]:
        if callable(self.build):
            return self.build
        module, _, fn = self.build.partition(":")
        if not self.available():
            raise SceneError(f"scene {self.name!r} is not available (module particledyn.scenes.{module} "
                             f"is missing)")
        return getattr(importlib.import_module(f"{__name__}.{module}"), fn)


#: Registered scenes by name (use :func:`available_scenes` for those that can be built).
SCENES: dict[str, Scene] = {}


def register(scene: Scene) -> Scene:
    """Adds ``scene`` to the registry (replacing one of the same name); returns it."""
    SCENES[scene.name] = scene
    return scene


def available_scenes() -> dict[str, Scene]:
    """The registered scenes whose builders can be imported, by name."""
    return {name: s for name, s in SCENES.items() if s.available()}


def get_scene(name: str) -> Scene:
    """Returns the built-in scene ``name`` or raises SceneError listing the known ones."""
    scene = SCENES.get(str(name))
    if scene is None or not scene.available():
        known = ", ".join(available_scenes())
        raise SceneError(f"unknown scene {name!r} (built-in scenes: {known}; or give a .toml scene file)")
    return scene


def default_dt(scene: Scene, system, solver) -> float:
    """The scene's dt, reduced to 0.8 of the solver's estimated stable step (a Gershgorin bound) when that is smaller.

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
    return max(1, round((1.0 / 60.0) / dt))


def _register_builtins() -> None:
    from . import builtin

    register(Scene("hanging-cloth", "a square cloth pinned at two corners swings down under gravity",
                   builtin.hanging_cloth, solver="verlet", dt=1.0e-3, duration=2.0, size=20,
                   size_help="particles per side", body="cloth"))
    register(Scene("rope", "a rope of springs and angle springs, nailed at one end, falls and swings",
                   builtin.rope, solver="verlet", dt=1.0e-3, duration=3.0, size=48,
                   size_help="particles", body="rope"))
    register(Scene("spring-network", "a large random spring network (approximate k-nearest "
                   "neighbours) hanging from its top layer", builtin.spring_network, solver="verlet",
                   dt=2.0e-3, duration=2.0, size=2000, size_help="particles", body="network"))
    # Scenes whose builders live in modules written alongside (imported on first use).
    register(Scene("cloth-drop", "a cloth dropped onto the floor beside a ramp: it lands on both and folds",
                   "collisions:cloth_drop",
                   solver="verlet", dt=1.0e-3, duration=2.0, size=20, size_help="particles per side",
                   body="cloth"))
    register(Scene("bouncing-balls", "balls thrown about in a closed box of six planes, settling on the floor",
                   "collisions:bouncing_balls", solver="verlet", dt=1.0e-3, duration=3.0, size=64,
                   size_help="balls", body="balls"))
    register(Scene("stiff-cloth", "a very stiff cloth (ks/m = 2e6) pinned at two corners, one implicit "
                   "Euler step per frame",
                   "stiff:stiff_cloth", solver="implicit-euler", dt=1.0 / 60.0, duration=2.0, size=32,
                   size_help="particles per side", body="cloth"))


_register_builtins()
