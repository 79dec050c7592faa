"""particledyn: Witkin's "Particle Dynamics" as vectorized NVIDIA Warp kernels.

    import particledyn as pd
    b = pd.Builder()
    grid = b.add_cloth_grid(32, 32, 0.02, origin=(0, 1, 0))
    b.nail(grid[0])
    b.add_force(pd.Gravity((0, -9.81, 0)))
    system = b.build(device="cpu", precision="float32")
    solver = pd.RK4()
    for _ in range(100):
        solver.step(system, 1e-3)

``import particledyn`` does not import Rerun: recordings import it on demand.
"""

from .builder import Builder
from .colliders import Planes
from .errors import InstabilityError, SceneError
from .forces import AngleSprings, Attractor, Drag, Field, Force, Gravity, Springs, Vortex, Wind
from .precision import Precision
from .solvers import (RK4, RK45, SOLVERS, ConvergenceError, Euler, ImplicitEuler, Midpoint, Solver,
                      SymplecticEuler, Verlet, make_solver)
from .system import ParticleSystem

__version__ = "0.1.0"

__all__ = [
    "Builder",
    "ParticleSystem",
    "SceneError",
    "InstabilityError",
    "Precision",
    "Planes",
    "Force",
    "Gravity",
    "Drag",
    "Springs",
    "AngleSprings",
    "Field",
    "Wind",
    "Attractor",
    "Vortex",
    "Solver",
    "Euler",
    "Midpoint",
    "RK4",
    "SymplecticEuler",
    "Verlet",
    "ImplicitEuler",
    "RK45",
    "ConvergenceError",
    "SOLVERS",
    "make_solver",
]
