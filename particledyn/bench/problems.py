"""The accuracy benchmark's problems: two with closed forms, a non-stiff and a stiff cloth.

Each :class:`Problem` builds its scene (a :class:`particledyn.Builder`), says how long to simulate,
how many times to save the positions on the way, the length that errors are divided by, the
largest fixed step of the dt sweep, and its exact solution where one exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..builder import Builder
from ..errors import SceneError
from ..forces import Drag, Gravity

__all__ = ["Problem", "damped_spring", "projectile", "cloth", "stiff_cloth", "hanging_cloth", "problems", "PROBLEMS",
           "DEFAULT_PROBLEMS", "HANGING_CLOTH_SOLVERS",
           "REFERENCE_CANDIDATES"]

G = (0.0, -9.81, 0.0)


@dataclass
class Problem:
    """One work-precision problem.

    Attributes:
        name: Short name (``--problems``). title: One line for tables and plots.
        build: Returns the scene's Builder.
        duration: Simulated time T [s]. saves: Positions are saved at T k / saves, k = 1..saves.
        scale: Length [m] that position errors are divided by (amplitude, distance, cloth size).
        dt0: Largest step of the fixed-step sweep [s] (a divisor of T / saves).
        exact: t [s] -> positions [n, 3] of the closed form, or None (a reference run is used).
        stiff: Whether SciPy's implicit peers (Radau, BDF) run on it.
        params: What the scene is made of, for the report.
    """

    name: str
    title: str
    build: Callable[[], Builder]
    duration: float
    saves: int
    scale: float
    dt0: float
    exact: Callable[[float], np.ndarray] | None = None
    stiff: bool = False
    params: dict = field(default_factory=dict)
    #: Largest fixed step of each solver's sweep [s] where it is not ``dt0`` (by solver name).
    dt0_by_solver: dict = field(default_factory=dict)
    #: (solver name, dt [s]): a fine float64 fixed-step reference instead of DOP853, whose own
    #: error is measured by halving its step; None: DOP853.
    fine_reference: tuple | None = None
    #: The solvers (sweep names) that run on it by default; None: every solver.
    solvers: tuple | None = None
    #: Least cap on one timed run [s] (a larger ``--max-run-seconds`` applies), None: none.
    min_run_seconds: float | None = None
    #: Wall-time budget of the whole problem [s] (reference included): the study at scale
    #: (:mod:`.accuracy.scale`); None: the plain sweeps.
    budget: float | None = None
    #: (solver name, dt [s]) of the reference's candidates at scale, most accurate first.
    reference_candidates: tuple = ()
    #: The summary's error levels where not the study's default.
    levels: tuple | None = None
    #: The error level whose horizon the study at scale reports: the last save up to which the
    #: floors (the reference's error, the precision twin's) let it be claimed.
    horizon_level: float = 1e-3

    def dt0_for(self, solver: str) -> float:
        """The largest fixed step of ``solver``'s sweep [s]."""
        return self.dt0_by_solver.get(solver, self.dt0)

    def save_times(self) -> np.ndarray:
        return self.duration * np.arange(1, self.saves + 1) / self.saves


def _fixed_dt0(duration: float, saves: int, target: float) -> float:
    """The largest dt <= target that divides one save interval into whole steps."""
    interval = duration / saves
    return interval / max(1, math.ceil(interval / target - 1e-9))


def damped_spring(duration: float = 5.0) -> Problem:
    """One particle on a zero-rest damped spring to a nailed anchor, moving in 3-D (closed form).

    x'' = -w^2 x - 2 zeta w x' per component, w = 2 pi rad/s (period 1 s), zeta = 0.05, from
    x0 = (0.3, 0, 0) m, v0 = (0, 0.5, 0.2) m/s. Errors are divided by the amplitude 0.3 m.
    """
    m, w, zeta = 1.0, 2.0 * math.pi, 0.05
    k, kd = m * w * w, 2.0 * zeta * w * m
    x0, v0 = np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.5, 0.2])

    def build():
        b = Builder()
        anchor = b.add_particle((0.0, 0.0, 0.0), mass=1.0)
        p = b.add_particle(tuple(x0), velocity=tuple(v0), mass=m)
        b.nail(anchor)
        b.add_spring(anchor, p, k, kd, rest_length=0.0)
        return b

    def exact(t):
        wd = w * math.sqrt(1.0 - zeta**2)
        x = math.exp(-zeta * w * t) * (x0 * math.cos(wd * t) + (v0 + zeta * w * x0) / wd * math.sin(wd * t))
        return np.stack([np.zeros(3), x])

    return Problem("spring", "damped spring (closed form)", build, duration, 10, 0.3,
                   _fixed_dt0(duration, 10, 0.1), exact,
                   params=dict(particles=1, k=k, kd=kd, m=m, omega=w, zeta=zeta))


def projectile(duration: float = 2.0) -> Problem:
    """A particle under gravity with strong linear drag b = k/m = 4 1/s (closed form).

    From x0 = (0, 1, 0) m, v0 = (3, 5, 1) m/s: v = vinf + (v0 - vinf) e^(-bt),
    x = x0 + vinf t + (v0 - vinf)(1 - e^(-bt))/b. Errors are divided by the distance flown.
    """
    m, kdrag = 0.5, 2.0
    beta = kdrag / m
    x0, v0, g = np.array([0.0, 1.0, 0.0]), np.array([3.0, 5.0, 1.0]), np.array(G)

    def build():
        b = Builder()
        b.add_particle(tuple(x0), velocity=tuple(v0), mass=m)
        b.add_force(Gravity(G))
        b.add_force(Drag(kdrag))
        return b

    def exact(t):
        vinf = g / beta
        return (x0 + vinf * t + (v0 - vinf) * (1.0 - math.exp(-beta * t)) / beta)[None, :]

    scale = float(np.linalg.norm(exact(duration)[0] - x0))
    return Problem("projectile", "projectile with drag (closed form)", build, duration, 10, scale,
                   _fixed_dt0(duration, 10, 0.2), exact, params=dict(particles=1, m=m, drag=kdrag))


def _cloth_builder(size: int, width: float, mass: float, ks: float, kd: float, drag: float = 0.0):
    def build():
        b = Builder()
        grid = b.add_cloth_grid(size, size, width / (size - 1), origin=(-0.5 * width, 0.0, -0.5 * width),
                                mass=mass, stiffness=ks, damping=kd)
        b.nail([grid[0, 0], grid[0, -1]])
        b.add_force(Gravity(G))
        if drag:
            b.add_force(Drag(drag))
        return b
    return build


def _omega_max(size: int, mass: float, ks: float) -> float:
    # Gershgorin: an interior particle has 12 springs (4 structural, 4 shear, 4 bend)
    return math.sqrt(2.0 * 12.0 * ks / mass)


def cloth(size: int = 32, duration: float = 1.0, ks: float = 50.0) -> Problem:
    """The non-stiff cloth of the work-precision study: size x size particles (1 m square, horizontal at first),
    structural + shear + bend springs ks = 50 N/m, kd = 0.01 N s/m, m = 1e-3 kg per particle,
    two corners of one edge nailed, gravity, 1 s. Errors: RMS particle distance / 1 m."""
    mass, kd = 1e-3, 0.01
    dt0 = _fixed_dt0(duration, 10, 5.5 / _omega_max(size, mass, ks))
    return Problem("cloth", f"cloth {size}x{size}, ks/m = {ks / mass:.0e} 1/s^2",
                   _cloth_builder(size, 1.0, mass, ks, kd), duration, 10, 1.0, dt0,
                   params=dict(particles=size * size, size=size, ks=ks, kd=kd, m=mass, width=1.0))


def stiff_cloth(size: int = 16, duration: float = 1.0) -> Problem:
    """A stiff cloth: size x size particles on a 0.5 m square, ks = 1e3 N/m and m = 1e-3 kg
    (ks/m = 1e6 1/s^2, omega_max ~ 4.9e3 rad/s), kd = 0.2 N s/m (damping ratio 0.1 per spring),
    two corners nailed, gravity. Errors: RMS particle distance / 0.5 m."""
    mass, ks, kd = 1e-3, 1e3, 0.2
    dt0 = _fixed_dt0(duration, 10, 5.5 / _omega_max(size, mass, ks))
    return Problem("stiff-cloth", f"stiff cloth {size}x{size}, ks/m = {ks / mass:.0e} 1/s^2",
                   _cloth_builder(size, 0.5, mass, ks, kd), duration, 10, 0.5, dt0, stiff=True,
                   params=dict(particles=size * size, size=size, ks=ks, kd=kd, m=mass, width=0.5))


#: The sweep names of the solvers that run on :func:`hanging_cloth`: every solver (implicit Euler and
#: BDF2 with each preconditioner, see ``sweeps.VARIANTS``), the cheapest first.
HANGING_CLOTH_SOLVERS = ("implicit-euler:multigrid", "bdf2:multigrid", "symplectic-euler", "verlet", "rk4",
                         "implicit-euler:jacobi", "bdf2:jacobi", "midpoint", "euler", "rk45", "dop853")
#: The explicit solvers among them (their sweeps start at 0.8 of their estimated stable step).
_EXPLICIT = ("symplectic-euler", "verlet", "rk4", "midpoint", "euler", "rk45", "dop853")
#: The reference's candidates, most accurate first: (solver, fraction of its estimated stable step).
#: RK4 at 0.8 of its limit costs about what symplectic Euler at 0.4 does (4 evaluations a step on
#: a 1.65x larger limit) at fourth order; Verlet at 0.8 (second order, one evaluation) and
#: symplectic Euler at 0.8 are the cheapest (a 1024 x 1024 cloth's second on a GPU).
REFERENCE_CANDIDATES = (("rk4", 0.125), ("rk4", 0.25), ("rk4", 0.5), ("rk4", 0.8), ("verlet", 0.8),
                        ("symplectic-euler", 0.8))


def _hanging_budget(size: int) -> float:
    """The default wall-time budget [s] of the hanging cloth's study at ``size``: 100 s at 256 and
    430 s from 512 on (a GPU's: on an H200 the 256 study over 1 s took 93 s; at 1024 over 0.5 s the
    float64 reference alone is 34 s, its check 67 s, its float32 twin 25 s: the study took 299 s at 430);
    150 s at 64 and 240 s at 128 (a CPU's)."""
    if size <= 64:
        return 150.0
    if size <= 128:
        return 240.0
    if size <= 256:
        return 100.0
    return 430.0


def hanging_cloth(size: int = 64, duration: float = 0.05, budget: float | None = None) -> Problem:
    """The built-in ``hanging-cloth`` scene (``particledyn run hanging-cloth --size N``) for
    ``duration`` [s], studied under a wall-time ``budget`` [s] (default :func:`_hanging_budget`;
    see :mod:`.accuracy.scale`).

    The reference: a float64 fixed-step run, the most accurate of :data:`REFERENCE_CANDIDATES`
    that fits half the budget, its own error measured by halving its step. Each explicit solver's
    sweep starts at 0.8 of its estimated stable step, the implicit ones at the largest step <= 1/60 s
    that divides a save interval (10 saves from 0.5 s on, else 5). Errors: RMS particle distance /
    1 m (the cloth's side)."""
    from ..scenes import cloth as scene_cloth
    from ..solvers import make_solver

    def build():
        return scene_cloth.hanging_cloth(size, 0)

    saves = 10 if duration >= 0.5 else 5
    system = build().build(device="cpu", precision="float64")
    stable = {name: system.max_stable_dt(make_solver(name, **({"adaptive": False} if name in ("rk45", "dop853")
                                                               else {}))) for name in _EXPLICIT}
    dt0 = {name: _fixed_dt0(duration, saves, 0.8 * limit) for name, limit in stable.items()}
    interval = duration / saves
    implicit = _fixed_dt0(duration, saves, 1.0 / 60.0)
    dt0.update({name: implicit for name in HANGING_CLOTH_SOLVERS if name not in _EXPLICIT})
    refs = tuple((name, _fixed_dt0(duration, saves, f * stable[name])) for name, f in REFERENCE_CANDIDATES)
    return Problem(f"hanging-cloth-{size}", f"hanging cloth {size}x{size} (the built-in scene), {duration:g} s",
                   build, duration, saves, 1.0, interval, dt0_by_solver=dt0,
                   fine_reference=refs[1], solvers=HANGING_CLOTH_SOLVERS, min_run_seconds=20.0,
                   budget=_hanging_budget(size) if budget is None else budget, reference_candidates=refs,
                   levels=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
                   params=dict(particles=size * size, size=size, omega_max=system.omega_max(),
                               stable_dt=stable))


#: Problem name -> constructor (the default study: :data:`DEFAULT_PROBLEMS`).
PROBLEMS = {"spring": damped_spring, "projectile": projectile, "cloth": cloth, "stiff-cloth": stiff_cloth,
            **{f"hanging-cloth-{n}": hanging_cloth for n in (64, 128, 256, 1024)}}

#: The problems run when none are named (the hanging cloths only on request: ``--problems``).
DEFAULT_PROBLEMS = ("spring", "projectile", "cloth", "stiff-cloth")


def check_problem_name(name) -> str:
    """``name`` if it names a problem (one of :data:`PROBLEMS`, or ``hanging-cloth-N`` for any N >= 2
    particles per side), else a SceneError naming it and the choices."""
    text = str(name)
    size = text[len("hanging-cloth-"):] if text.startswith("hanging-cloth-") else ""
    if size.isascii() and size.isdigit() and int(size) >= 2:
        return text  # (any size: the listed ones are examples)
    if text not in PROBLEMS:
        raise SceneError(f"unknown problem {text!r} (choose from: {', '.join(PROBLEMS)}; "
                         "hanging-cloth-N for any N >= 2 particles per side)")
    return text


def problems(names=None, *, quick: bool = False, size: int | None = None, duration: float | None = None,
             stiffness: float | None = None, budget: float | None = None) -> list[Problem]:
    """The problems by name (all by default); ``quick`` makes them small and short.

    ``size``, ``duration`` and ``stiffness`` override the non-stiff cloth's (``duration`` also
    the stiff cloth's and the hanging cloths'); ``budget`` [s] the hanging cloths' wall-time budget.
    """
    names = list(DEFAULT_PROBLEMS) if not names else [check_problem_name(name) for name in names]
    out = []
    for name in names:
        if name == "spring":
            out.append(damped_spring(2.0 if quick else 5.0))
        elif name == "projectile":
            out.append(projectile(1.0 if quick else 2.0))
        elif name == "cloth":
            out.append(cloth(size or (8 if quick else 32), duration or (0.25 if quick else 1.0),
                             stiffness or 50.0))
        elif name == "stiff-cloth":
            out.append(stiff_cloth(6 if quick else 16, duration or (0.1 if quick else 1.0)))
        elif name.startswith("hanging-cloth-"):
            out.append(hanging_cloth(int(name[len("hanging-cloth-"):]), duration or 0.05, budget))
    return out
