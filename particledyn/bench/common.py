"""What every benchmark shares: the benchmark cloth, the Newton peer model, device names, timing."""

from __future__ import annotations

import os

import numpy as np
import warp as wp

from ..builder import Builder
from ..forces import Gravity

__all__ = ["cloth_scene", "newton_peer", "device_name"]


def cloth_scene(size: int, *, stiffness: float = 500.0, mass: float = 0.01, damping: float = 0.05,
                spacing: float | None = None) -> Builder:
    """A size x size cloth hanging from its first row under gravity (the benchmark scene)."""
    spacing = 1.0 / (size - 1) if spacing is None else spacing
    b = Builder()
    grid = b.add_cloth_grid(size, size, spacing, origin=(-0.5, 1.5, 0.0), mass=mass, stiffness=stiffness,
                            damping=damping, plane="xy")
    b.nail(grid[-1])
    b.add_force(Gravity((0.0, -9.81, 0.0)))
    return b


def newton_peer(system, device, shapes=None):
    """The same springs, masses and nails as a Newton 1.8 model with its SolverSemiImplicit.

    Newton is not a dependency: this imports it on demand. Gravity is -9.81 along y; nailed
    particles get zero mass (Newton's kinematic particles); particle contact is off.

    Returns:
        (model, solver)
    """
    import newton

    b = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    x = system.positions()
    b.add_particles(x.tolist(), system.velocities().tolist(),
                    np.where(system.nailed, 0.0, system.masses).tolist(), radius=[1e-3] * len(x))
    springs = next(f for f in system.forces if hasattr(f, "spring_count"))
    b.spring_indices.extend(springs.ends.reshape(-1).tolist())
    b.spring_stiffness.extend(springs.stiffness.tolist())
    b.spring_damping.extend(springs.damping.tolist())
    b.spring_control.extend([0.0] * springs.spring_count)
    b.spring_rest_length.extend(springs.rest_length.tolist())
    if shapes is not None:
        shapes(b)
    model = b.finalize(device=device)
    model.particle_grid = None  # no particle-particle contact: springs and gravity only
    return model, newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False)


def device_name(device) -> str:
    d = wp.get_device(device)
    return d.name if d.is_cuda else f"cpu ({os.cpu_count()} cores)"
