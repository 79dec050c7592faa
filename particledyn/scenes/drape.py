"""Scenes with shape colliders: a cloth draped over a sphere on a table, and a napkin (a cloth
made from a mesh file shipped with the package) dropped onto a ball (a mesh collider)."""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..builder import Builder
from ..errors import SceneError
from ..forces import Drag, Gravity
from ..forces.gravity import GRAVITY
from ..meshes import load_mesh
from .cloth import add_cloth
from .material import check_non_negative, check_positive, check_size

__all__ = ["drape", "napkin", "mesh_path"]


def mesh_path(name: str) -> str:
    """The path of a mesh file shipped in ``particledyn/scenes/meshes`` ("napkin.obj", "ball.obj")."""
    return str(resources.files(__package__).joinpath("meshes", name))


def drape(size: int = 24, seed: int = 0, *, width: float = 1.2, total_mass: float = 0.3,
          stretch_stiffness: float = 300.0, damping_ratio: float = 0.002, drag: float = 0.3,
          table_friction: float = 0.2, sphere_friction: float = 0.4) -> Builder:
    """A square cloth falls onto a sphere standing on a table and slides off the table's edge.

    The part of the cloth over the table's +x edge pulls it across the table (little friction there)
    until it slides off that edge.

    The table is a box 1.2 m x 1.0 m whose top is 0.4 m up, its +x edge at x = 0.6; the sphere (radius
    0.2 m) stands on it at x = -0.25; the floor is a plane at y = 0; all have thickness 5 mm. The cloth
    (``size`` particles per side, springs as in :func:`particledyn.scenes.cloth.add_cloth`) starts
    horizontal 1 m up, its center 0.15 m toward +x from the table's (the seed shifts it by up to 2 cm).

    Args:
        size: Particles per side (>= 2).
        seed: Seed of the starting shift.
        width: Side of the cloth [m].
        total_mass: Mass of the cloth [kg].
        stretch_stiffness: 2-D stretch modulus Y [N/m].
        damping_ratio: Damping ratio of the cloth's stretch mode.
        drag: Drag rate [1/s].
        table_friction, sphere_friction: Coulomb coefficients of the table (and floor) and the sphere.
    """
    check_non_negative("drape", drag=drag, table_friction=table_friction, sphere_friction=sphere_friction)
    check_positive("drape", width=width)
    rng = np.random.default_rng(seed)
    shift = rng.uniform(-0.02, 0.02, size=3)
    b = Builder()
    origin = np.array([0.15 - 0.5 * width, 1.0, -0.5 * width]) + shift
    grid = add_cloth(b, size, width=width, total_mass=total_mass, stretch_stiffness=stretch_stiffness,
                     damping_ratio=damping_ratio, origin=origin, where="drape")
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(drag * total_mass / grid.size))
    thickness = 0.005
    b.add_box((0.0, 0.2, 0.0), (0.6, 0.2, 0.5), restitution=0.0, friction=table_friction, thickness=thickness)
    b.add_sphere((-0.25, 0.6, 0.0), 0.2, restitution=0.0, friction=sphere_friction, thickness=thickness)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.0, friction=table_friction)
    return b


def napkin(size: int = 1, seed: int = 0, *, density: float = 0.2, stiffness: float = 40.0,
           damping: float = 0.02, bend_stiffness: float = 2.0, friction: float = 0.3) -> Builder:
    """A round napkin, a cloth made from a mesh file, drops onto a ball, a mesh collider.

    The napkin is ``meshes/napkin.obj`` (a disc of radius 0.5 m, 217 vertices, 384 triangles) dropped
    from 0.9 m onto ``meshes/ball.obj`` (an icosphere of radius 0.35 m, 320 triangles) on the floor.
    The mesh files fix the resolution: ``size`` must be 1 (another was ignored, in silence).

    Args:
        size: 1 (the mesh file sets the resolution).
        seed: Seed of the starting shift (up to 2 cm).
        density: Areal density [kg/m^2].
        stiffness, damping: Structural springs' ks [N/m] and kd [N s/m].
        bend_stiffness: The flip springs' ks [N/m].
        friction: Coulomb coefficient of the ball and the floor.
    """
    if check_size(size, 1, "size", "napkin") != 1:
        raise SceneError(f"napkin: the mesh file sets the resolution: size must be 1, got {size}")
    check_non_negative("napkin", friction=friction)
    rng = np.random.default_rng(seed)
    vertices, faces = load_mesh(mesh_path("napkin.obj"))
    ball_v, ball_f = load_mesh(mesh_path("ball.obj"))
    b = Builder()
    b.add_cloth_mesh(vertices + np.array([0.05, 0.9, 0.0]) + rng.uniform(-0.02, 0.02, size=3), faces,
                     density=density, stiffness=stiffness, damping=damping, bend_stiffness=bend_stiffness)
    b.add_force(Gravity(GRAVITY))
    b.add_mesh_collider(ball_v + np.array([0.0, 0.35, 0.0]), ball_f, restitution=0.0, friction=friction,
                        thickness=0.005)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.0, friction=friction)
    return b
