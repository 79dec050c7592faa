"""ODE solvers behind Witkin's solver interface; ``make_solver`` by CLI name."""

from __future__ import annotations

from ..errors import SceneError
from .base import FusedStep, Solver
from .bdf2 import BDF2
from .dop853 import DOP853
from .explicit import RK4, Euler, Midpoint
from .implicit import ConvergenceError, ImplicitEuler
from .rk45 import RK45
from .symplectic import SymplecticEuler, Verlet

__all__ = ["Solver", "FusedStep", "Euler", "Midpoint", "RK4", "SymplecticEuler", "Verlet", "ImplicitEuler", "RK45",
           "DOP853", "ConvergenceError", "BDF2", "SOLVERS", "make_solver"]

#: CLI name -> solver class.
SOLVERS: dict[str, type[Solver]] = {
    "euler": Euler,
    "midpoint": Midpoint,
    "rk4": RK4,
    "symplectic-euler": SymplecticEuler,
    "verlet": Verlet,
    "implicit-euler": ImplicitEuler,
    "bdf2": BDF2,
    "rk45": RK45,
    "dop853": DOP853,
}
Solver.registry = SOLVERS  # (the solvers a refusal suggests)


def make_solver(name: str, **options) -> Solver:
    """Returns a new solver by CLI name (``euler``, ``midpoint``, ``rk4``, ``symplectic-euler``,
    ``verlet``, ``implicit-euler``, ``bdf2``, ``rk45``, ``dop853``); ``options`` go to its constructor."""
    key = str(name).strip().lower().replace("_", "-")
    cls = SOLVERS.get(key)
    if cls is None:
        raise SceneError(f"unknown solver {name!r} (choose from: {', '.join(SOLVERS)})")
    try:
        return cls(**options)
    except TypeError as e:
        raise SceneError(f"solver {key!r}: {e}") from None
