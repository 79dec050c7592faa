"""particledyn: Witkin's "Particle Dynamics" as vectorized NVIDIA Warp kernels.

    import particledyn as pd
    b = pd.Builder()
    grid = b.add_cloth_grid(32, 32, 0.02, origin=(0, 1, 0))
    b.nail(grid[0])
    b.add_force(pd.Gravity((0, -9.81, 0)))
    system = b.build(device="cpu", precision="float32")
    system.run(pd.RK4(), 1e-3, 100)   # the fast path; pd.RK4().step(system, 1e-3) is the reference

``import particledyn`` does not import Rerun: recordings import it on demand. Warp starts
quietly the first time a name here needs it (no banner, no module-load lines, no missing-driver
warning); call ``pd.init_warp(verbose=True)`` first for Warp's messages.
"""


def _find_kernels() -> None:
    """Makes ``particledyn.kernels`` importable when running from a source checkout.

    An install (regular or editable) maps the top-level ``kernels/`` folder to
    ``particledyn.kernels``. A Python started in the checkout's root imports ``particledyn`` from
    the folder beside it instead, which has no ``kernels`` inside: load the checkout's
    ``kernels/`` under that name then.
    """
    import importlib.util
    import os
    import sys

    if importlib.util.find_spec(__name__ + ".kernels") is not None:
        return
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "kernels")
    init = os.path.join(src, "__init__.py")
    if not os.path.isfile(init):
        return
    spec = importlib.util.spec_from_file_location(__name__ + ".kernels", init, submodule_search_locations=[src])
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    globals()["kernels"] = module  # as the import system does for an installed package


_find_kernels()

from .errors import InstabilityError, SceneError

# The public names, imported on first use (PEP 562): `import particledyn` stays light (no Warp
# until something needs it), so that the command line can set up its signal handling first and a
# Ctrl-C during start-up is handled like any other.
_LAZY = {
    "Batch": "batch",
    "Builder": "builder",
    "Collider": "colliders", "Planes": "colliders",
    "Sphere": "shapes", "Box": "shapes", "Capsule": "shapes", "MeshCollider": "shapes", "SDFCollider": "shapes",
    "load_mesh": "meshes",
    "AngleSprings": "forces", "Attractor": "forces", "Drag": "forces", "Field": "forces", "Force": "forces",
    "Gravity": "forces", "MouseSpring": "forces", "Springs": "forces", "Vortex": "forces", "Wind": "forces",
    "Precision": "precision",
    "Recorder": "recorder", "RecordingError": "recorder", "record": "recorder",
    "RK4": "solvers", "RK45": "solvers", "DOP853": "solvers", "SOLVERS": "solvers", "ConvergenceError": "solvers",
    "Euler": "solvers",
    "ImplicitEuler": "solvers", "BDF2": "solvers", "Midpoint": "solvers", "Solver": "solvers", "SymplecticEuler": "solvers",
    "Verlet": "solvers", "make_solver": "solvers",
    "Sandbox": "sandbox",
    "init_warp": "quiet",
    "ParticleSystem": "system",
}


#: Submodules reachable as attributes before their first import (``pd.examples.run``).
_SUBMODULES = {"examples"}


def __getattr__(name: str):
    if name in _SUBMODULES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'particledyn' has no attribute {name!r}")
    import importlib

    if module != "quiet":  # Warp starts quietly unless pd.init_warp(verbose=True) came first
        from .quiet import start_quietly

        start_quietly()

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | _SUBMODULES)


__version__ = "0.1.0"

__all__ = [
    "Batch",
    "Builder",
    "ParticleSystem",
    "SceneError",
    "InstabilityError",
    "Precision",
    "Collider",
    "Recorder",
    "RecordingError",
    "record",
    "Planes",
    "Sphere",
    "Box",
    "Capsule",
    "MeshCollider",
    "SDFCollider",
    "load_mesh",
    "Force",
    "Gravity",
    "Drag",
    "Springs",
    "AngleSprings",
    "Field",
    "Wind",
    "Attractor",
    "Vortex",
    "MouseSpring",
    "Sandbox",
    "Solver",
    "Euler",
    "Midpoint",
    "RK4",
    "SymplecticEuler",
    "Verlet",
    "ImplicitEuler",
    "BDF2",
    "RK45",
    "DOP853",
    "ConvergenceError",
    "SOLVERS",
    "make_solver",
    "init_warp",
]
