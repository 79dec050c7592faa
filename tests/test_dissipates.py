"""Each force, collider and solver says what it takes from (or adds to) the mechanical energy
besides the integrator's error (``dissipates(system)``); a run's summary lists those answers, so a
force or collider written outside the package is named too."""

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.cli import energy_sources


def _system(*forces, planes=()):
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 1.0, 0.0], [0.1, 1.0, 0.0]]), np.zeros((2, 3)), masses=[1.0, 1.0])
    for force in forces:
        b.add_force(force)
    for restitution, friction in planes:
        b.add_plane((0, 0, 0), (0, 1, 0), restitution=restitution, friction=friction)
    return b.build(device="cpu")


def test_forces_name_their_damping_only_when_it_is_there():
    s = _system()
    assert pd.Drag(0.0).dissipates(s) == [] and pd.Drag(0.3).dissipates(s) == ["drag"]
    assert pd.Wind((1, 0, 0), 0.0).dissipates(s) == [] and pd.Wind((1, 0, 0), 0.5).dissipates(s) == ["wind"]
    assert pd.Gravity((0, -9.81, 0)).dissipates(s) == []
    assert pd.Attractor((0, 0, 0), 1.0).dissipates(s) == []  # a potential: its work is in the energy
    assert pd.Vortex((0, 0, 0)).dissipates(s) == ["work by vortex"]  # no potential


def test_springs_and_angle_springs_say_so_per_damping():
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 1.0, 0.0], [0.1, 1.0, 0.0], [0.2, 1.1, 0.0]]), np.zeros((3, 3)))
    b.add_springs([0, 1], [1, 2], 10.0, 0.0)
    b.add_angle_springs([0], [1], [2], 1.0, 0.0)
    s = b.build(device="cpu")
    assert [f.dissipates(s) for f in s.forces] == [[], []]
    assert energy_sources(s, pd.Verlet()) == []
    b.add_springs([0], [2], 10.0, 0.5)
    b.add_angle_springs([2], [1], [0], 1.0, 0.2)
    s = b.build(device="cpu")
    assert set(energy_sources(s, pd.Verlet())) == {"spring damping", "angle-spring damping"}


def test_a_force_of_ones_own_without_a_potential_is_named():
    @wp.kernel
    def push(f_out: wp.array(dtype=wp.vec3)):  # f = (1, 0, 0) on every particle
        i = wp.tid()
        f_out[i] = f_out[i] + wp.vec3(1.0, 0.0, 0.0)

    class Push(pd.Force):
        name = "push"

        def apply(self, system, x, v, t, f_out):
            wp.launch(push, dim=system.particle_count, outputs=[f_out], device=system.device)

    s = _system(Push())
    assert energy_sources(s, pd.Verlet()) == ["work by push"]


def test_colliders_name_bounces_and_friction():
    assert energy_sources(_system(planes=[(1.0, 0.0)]), pd.Verlet()) == []
    assert energy_sources(_system(planes=[(0.5, 0.0)]), pd.Verlet()) == ["inelastic bounces"]
    assert energy_sources(_system(planes=[(1.0, 0.2)]), pd.Verlet()) == ["friction"]


def test_a_collider_of_ones_own_with_restitution_is_named():
    class Bumper(pd.Collider):
        name = "bumper"
        restitution = np.array([0.3])
        friction = np.array([0.0])

        def respond(self, system, x0, v0, a0, dt):
            pass

    s = _system()
    assert Bumper().dissipates(s) == ["inelastic bounces"]
    assert pd.Collider().dissipates(s) == []  # nothing to lose


def test_implicit_euler_names_its_numerical_damping_and_the_explicit_solvers_nothing():
    s = _system()
    assert pd.ImplicitEuler().dissipates(s) == ["implicit Euler's numerical damping"]
    assert energy_sources(s, pd.ImplicitEuler()) == ["implicit Euler's numerical damping"]
    for name in ("euler", "midpoint", "rk4", "symplectic-euler", "verlet", "rk45", "dop853"):
        assert energy_sources(s, pd.make_solver(name)) == [], name
