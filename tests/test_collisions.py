"""Colliders ("Bouncing off the Walls") against closed forms, invariants and a NumPy oracle.

Oracles: apex heights e^(2k) H0 and rest time sqrt(2 H0/g)(1+e)/(1-e) of a bouncing ball; e^2 of the
normal energy kept by a bounce; Coulomb stopping distance v^2/(2 mu g) and the ramp law
x = 1/2 g (sin th - mu cos th) t^2; frictionless contact leaves tangential momentum alone; the
notes' contact rule F' = F_T written in NumPy.
"""

import math

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.scenes.collisions import bouncing_balls, cloth_drop

G = 9.81
BASE = ["euler", "midpoint", "rk4", "symplectic-euler", "verlet"]
# every registered solver: the hooks must work for any solver that calls deriv_eval / begin_step / end_step
SOLVERS = BASE + [name for name in ("implicit-euler", "rk45") if name in pd.SOLVERS]
FIRST_ORDER = {"euler", "symplectic-euler", "implicit-euler"}
CHEAP = [(name, "float64") for name in SOLVERS] + [("rk4", "float32"), ("symplectic-euler", "float32")]


def one_particle(position, velocity=(0.0, 0.0, 0.0), planes=(((0, 0, 0), (0, 1, 0), 0.5, 0.0),), *,
                 precision="float64", device="cpu"):
    b = pd.Builder()
    b.add_particle(position, velocity, mass=0.7)
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    for point, normal, e, mu in planes:
        b.add_plane(point, normal, restitution=e, friction=mu)
    return b.build(device=device, precision=precision)


def run(system, solver, dt, steps):
    """Steps ``steps`` times; returns positions and velocities after each step, shape [steps, n, 3]."""
    xs, vs = [], []
    for _ in range(steps):
        solver.step(system, dt)
        xs.append(system.positions())
        vs.append(system.velocities())
    return np.array(xs), np.array(vs)


def tilted(theta):
    """Unit normal of a plane through the origin tilted by theta about z, and its downhill direction."""
    return np.array([-math.sin(theta), math.cos(theta), 0.0]), np.array([-math.cos(theta), -math.sin(theta), 0.0])


# --- bounces ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name,precision", CHEAP)
def test_ball_apex_heights_and_time_to_rest(name, precision):
    H0, e, dt = 0.5, 0.5, 1.0e-3
    t_rest = math.sqrt(2 * H0 / G) * (1 + e) / (1 - e)
    system = one_particle((0.0, H0, 0.0), planes=[((0, 0, 0), (0, 1, 0), e, 0.0)], precision=precision)
    x, v = run(system, pd.make_solver(name), dt, int(1.1 * t_rest / dt))
    y, vy = x[:, 0, 1], v[:, 0, 1]
    assert y.min() >= 0.0  # never below the floor, not even by rounding
    peaks = np.flatnonzero((vy[:-1] > 0) & (vy[1:] <= 0))[:3]
    apex = np.maximum(y[peaks], y[peaks + 1])
    k = np.arange(1, 4)
    expected = e ** (2 * k) * H0
    if name in FIRST_ORDER:  # the solver's own O(dt) error in flight, relative g dt / v_k
        tol = 4 * G * dt / (e**k * math.sqrt(2 * G * H0))
    else:
        tol = 1e-3
    np.testing.assert_array_less(np.abs(apex - expected) / expected, tol)
    moving = np.flatnonzero((y != 0.0) | (vy != 0.0))
    rested = (moving[-1] + 1) * dt  # from here on: exactly on the floor and exactly still
    # the Zeno tail is cut once a bounce could not leave the floor for a step (speed eps_v + g dt)
    cut = 2 * (1e-3 + G * dt) / (G * (1 - e))
    slack = 0.03 * t_rest if name in FIRST_ORDER else cut + 3 * dt
    assert abs(rested - t_rest) < slack, (rested, t_rest)
    assert rested < 1.05 * t_rest


@pytest.mark.parametrize("name,precision", CHEAP)
def test_fast_particle_never_ends_behind_the_plane(name, precision, device):
    e, dt = 0.8, 0.01  # 100 m/s: a metre per step, twice the distance to the wall
    system = one_particle((0.0, 0.5, 0.0), (0.0, -100.0, 0.0), planes=[((0, 0, 0), (0, 1, 0), e, 0.0)],
                          precision=precision, device=device)
    x, v = run(system, pd.make_solver(name), dt, 6)
    y, vy = x[:, 0, 1], v[:, 0, 1]
    assert y.min() >= 0.0
    assert np.all(vy > 0)  # bounced on the first step and still rising
    energy = 0.5 * vy[0] ** 2 + G * y[0]
    assert energy / (0.5 * 100.0**2 + G * 0.5) == pytest.approx(e * e, rel=1e-4)
    assert y[0] == pytest.approx(0.5 * e, rel=2e-2)  # bounced half way through the step


@pytest.mark.parametrize("name", SOLVERS)
def test_fast_particles_stay_in_a_box(name, device):
    rng = np.random.default_rng(3)
    b = pd.Builder()
    b.add_particles(rng.uniform(-0.9, 0.9, (64, 3)), rng.normal(0.0, 60.0, (64, 3)))
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    normal, _ = tilted(0.3)
    b.add_plane((0.0, -1.0, 0.0), normal, restitution=0.9)  # a tilted floor
    for axis in range(3):
        n = np.zeros(3)
        n[axis] = 1.0
        if axis != 1:
            b.add_plane(-n, n, restitution=0.9)
        b.add_plane(n, -n, restitution=0.9)
    system = b.build(device=device, precision="float32")
    x, _ = run(system, pd.make_solver(name), 0.01, 40)
    assert np.abs(x[..., [0, 2]]).max() <= 1.0 and x[..., 1].max() <= 1.0
    floor = (x - np.array([0.0, -1.0, 0.0])) @ normal
    assert floor.min() >= -1e-6  # float32 rounding of a tilted plane


# --- resting contact -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SOLVERS)
def test_particle_on_the_floor_stays_exactly_at_rest(name, precision, device):
    start = np.array([0.3, -0.37, 0.2])
    system = one_particle(start, planes=[((5.0, -0.37, 1.0), (0, 1, 0), 0.5, 0.0)], precision=precision,
                          device=device)
    x, v = run(system, pd.make_solver(name), 0.025, 400)  # ten seconds
    np.testing.assert_array_equal(x[:, 0], np.broadcast_to(start.astype(precision), x[:, 0].shape))
    assert not v.any()


@pytest.mark.parametrize("name", SOLVERS)
def test_particle_held_by_static_friction_on_a_ramp(name, precision, device):
    normal, _ = tilted(0.3)  # tan 0.3 = 0.31 < mu
    system = one_particle((0.0, 0.0, 0.0), planes=[((0, 0, 0), normal, 0.5, 0.5)], precision=precision,
                          device=device)
    x, v = run(system, pd.make_solver(name), 0.02, 250)
    assert np.abs(x).max() <= 10 * np.finfo(precision).eps
    assert not v.any()


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("mu", [0.0, 0.15])
def test_sliding_down_a_ramp_follows_the_friction_law(name, mu):
    theta, T, dt = 0.3, 0.8, 2e-3
    normal, down = tilted(theta)
    system = one_particle((0.0, 0.0, 0.0), planes=[((0, 0, 0), normal, 0.5, mu)])
    x, _ = run(system, pd.make_solver(name), dt, int(T / dt))
    a = G * (math.sin(theta) - mu * math.cos(theta))
    along, off = x[-1, 0] @ down, x[:, 0] @ normal
    tol = a * T * dt if name in FIRST_ORDER else 1e-9
    assert along == pytest.approx(0.5 * a * T**2, abs=tol)
    assert np.abs(off).max() < 1e-12  # on the ramp all the way: no sinking, no hopping
    assert abs(x[-1, 0, 2]) < 1e-12


@pytest.mark.parametrize("name,precision", CHEAP)
def test_friction_stops_a_sliding_particle_after_v2_over_2_mu_g(name, precision):
    v0, mu, dt = 2.0, 0.5, 1e-3
    system = one_particle((0.0, 0.0, 0.0), (v0 * 0.6, 0.0, v0 * 0.8), planes=[((0, 0, 0), (0, 1, 0), 0.5, mu)],
                          precision=precision)
    t_stop = v0 / (mu * G)
    x, v = run(system, pd.make_solver(name), dt, int(1.5 * t_stop / dt))
    distance = np.linalg.norm(x[-1, 0])
    tol = 1.5 * v0 * dt if name in FIRST_ORDER else 2 * mu * G * dt * dt + 1e-5
    assert distance == pytest.approx(v0**2 / (2 * mu * G), abs=tol)
    np.testing.assert_allclose(x[-1, 0, [0, 2]] / distance, [0.6, 0.8], rtol=1e-5)  # straight line
    still = np.flatnonzero(np.any(v[:, 0] != 0.0, axis=1))[-1] + 1
    assert abs(still * dt - t_stop) <= 2 * dt
    assert np.all(x[still:, 0] == x[-1, 0]) and not x[:, 0, 1].any()  # stopped for good, no creep


# --- cloth -----------------------------------------------------------------------------------------


def cloth_on_ramp(mu, precision="float32", device="cpu", n=6, theta=0.2):
    b = pd.Builder()
    b.add_cloth_grid(n, n, 0.4 / (n - 1), origin=(-0.2, 0.12, -0.2), mass=0.01, stiffness=100.0, damping=0.02,
                     bend_stiffness=10.0)
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    normal, down = tilted(theta)
    b.add_plane((0.0, 0.0, 0.0), normal, restitution=0.0, friction=mu)
    return b.build(device=device, precision=precision), normal, down


CLOTH = ["symplectic-euler", "verlet", "rk4"] + [name for name in ("implicit-euler",) if name in pd.SOLVERS]


@pytest.mark.parametrize("name", CLOTH)
def test_dropped_cloth_ends_resting_on_the_floor(name, device):
    # The floor is tilted so that the cloth lands edge first, folds down and is held by friction.
    system, normal, _ = cloth_on_ramp(0.5, device=device)
    x, v = run(system, pd.make_solver(name), 1e-3, 1400)
    d = x @ normal
    assert d.min() >= -1e-6  # no particle below the floor at any step (float32 rounding)
    assert d[:100].max() > 0.05  # it did fall
    assert np.abs(d[-1]).max() <= 1e-6  # all of it on the floor at the end
    assert not v[-200:].any() and np.all(x[-200:] == x[-1])  # settled: exactly still, no creep, no jitter


@pytest.mark.parametrize("name", ["verlet", "rk4"])
def test_frictionless_contact_leaves_tangential_momentum_alone(name):
    # Contact forces and bounces are normal to the floor: the cloth's centre of mass accelerates
    # down the slope at exactly g sin(theta) while it lands, bounces and slides.
    theta, dt, steps = 0.2, 1e-3, 400
    system, normal, down = cloth_on_ramp(0.0, precision="float64", theta=theta)
    _, v = run(system, pd.make_solver(name), dt, steps)
    t = dt * np.arange(1, steps + 1)
    com = v.mean(axis=1)
    np.testing.assert_allclose(com @ down, G * math.sin(theta) * t, rtol=1e-9)
    assert np.abs(com[:, 2]).max() < 1e-12
    assert np.abs((system.positions() @ normal)).max() < 1e-12


# --- the contact force against NumPy ---------------------------------------------------------------


def contact_reference(x, v, f, points, normals, mu, eps, eps_v):
    """The notes' contact force for each plane in turn: F' = F_T plus Coulomb friction."""
    f = f.copy()
    for p, n, m in zip(points, normals, mu):
        fn = f @ n
        on = ((x - p) @ n < eps) & (np.abs(v @ n) < eps_v) & (fn < 0)
        f_t = f - fn[:, None] * n
        v_t = v - (v @ n)[:, None] * n
        speed, pull = np.linalg.norm(v_t, axis=1), np.linalg.norm(f_t, axis=1)
        cap = -m * fn
        kinetic = -(cap / np.where(speed > 0, speed, 1))[:, None] * v_t
        static = np.where((pull <= cap)[:, None], -f_t, -(cap / np.where(pull > 0, pull, 1))[:, None] * f_t)
        f = np.where(on[:, None], f_t + np.where((speed > 0)[:, None], kinetic, static), f)
    return f


def test_contact_force_matches_numpy(device, precision):
    rng = np.random.default_rng(7)
    n = 400
    normals = np.array([[0.0, 1.0, 0.0], tilted(0.4)[0]])
    x = rng.uniform(-1, 1, (n, 3))
    gap = rng.choice([-3e-5, -5e-6, 0.0, 5e-6, 3e-5], n)  # distances clear of eps = 1e-5, either way
    for half, normal in ((slice(0, n // 2), normals[0]), (slice(n // 2, n), normals[1])):
        x[half] -= np.outer(x[half] @ normal - gap[half], normal)
    v = rng.normal(0, 1, (n, 3)) * rng.choice([0.0, 1e-4, 1.0], (n, 1))
    v[::7] = 0.0
    b = pd.Builder()
    b.add_particles(x, v, rng.uniform(0.5, 2.0, n))
    b.add_force(pd.Gravity((0.3, -G, 0.1)))
    b.add_plane((0, 0, 0), normals[0], friction=0.02)  # too little to hold the sideways pull: slides
    b.add_plane((0, 0, 0), normals[1], friction=2.0)
    system = b.build(device=device, precision=precision)
    planes = system.colliders[0]
    m = system.masses
    xs, vs = system.positions(), system.velocities()
    f = np.broadcast_to(m[:, None] * np.array([0.3, -G, 0.1]), (n, 3))
    expected = contact_reference(xs.astype(np.float64), vs.astype(np.float64), f, planes.points, planes.normals,
                                 planes.friction, planes.contact_distance, planes.contact_speed)
    vdot = system.deriv_eval().numpy().reshape(2, n, 3)[1]
    tol = 1e-5 if precision == "float32" else 1e-12
    np.testing.assert_allclose(vdot, expected / m[:, None], atol=tol * G, rtol=tol)
    touching = (np.abs(expected - f) > 1e-3).any(axis=1)
    assert 50 < touching.sum() < n  # the test exercises contact and free particles


# --- the collider object, scenes, and what a scene without planes runs -----------------------------


def test_add_plane_makes_one_planes_collider_and_checks_input():
    b = pd.Builder()
    b.add_particle((0, 1, 0))
    assert b.add_plane((0, 0, 0), (0, 2, 0)) == 0
    assert b.add_plane((1, 0, 0), (-3, 0, 0), restitution=1.0, friction=0.2) == 1
    system = b.build()
    (planes,) = system.colliders
    assert isinstance(planes, pd.Planes) and planes.plane_count == 2 and "Planes" in pd.__all__
    np.testing.assert_allclose(planes.normals, [[0, 1, 0], [-1, 0, 0]])
    np.testing.assert_allclose(planes.restitution, [0.5, 1.0])
    np.testing.assert_allclose(planes.friction, [0.0, 0.2])
    for args, kwargs, words in [
        (((0, np.nan, 0), (0, 1, 0)), {}, "plane 2: point"),
        (((0, 0, 0), (0, 0, 0)), {}, "plane 2: normal"),
        (((0, 0, 0), (0, np.inf, 0)), {}, "plane 2: normal"),
        (((0, 0, 0), (0, 1)), {}, "plane 2: normal"),
        (((0, 0, 0), (0, 1, 0)), {"restitution": 1.5}, "plane 2: restitution"),
        (((0, 0, 0), (0, 1, 0)), {"restitution": -0.1}, "plane 2: restitution"),
        (((0, 0, 0), (0, 1, 0)), {"friction": -1.0}, "plane 2: friction"),
    ]:
        with pytest.raises(pd.SceneError, match=words):
            b.add_plane(*args, **kwargs)
    with pytest.raises(pd.SceneError, match="contact_distance"):
        pd.Planes(contact_distance=0.0)


def test_scene_without_planes_launches_no_collision_kernel(monkeypatch):
    launched = []
    real_launch = wp.launch

    def spy(kernel, *args, **kwargs):
        launched.append(kernel.module.name)
        return real_launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    b = pd.Builder()
    b.add_particles(np.zeros((4, 3)))
    b.add_force(pd.Gravity())
    plain = b.build()
    assert plain.colliders == [] and plain._start is None
    for name in ("rk4", "verlet"):
        pd.make_solver(name).step(plain, 1e-3)
    assert launched and not any("colliders" in m for m in launched)
    b.add_plane((0, -1, 0), (0, 1, 0))
    pd.RK4().step(b.build(), 1e-3)
    assert any("colliders" in m for m in launched)  # the spy does see them when there are planes


@pytest.mark.parametrize("scene,size", [(cloth_drop, 5), (bouncing_balls, 24)])
def test_collision_scenes_build_run_and_repeat_bit_for_bit(scene, size):
    doc = scene.__doc__.strip().splitlines()[0]
    assert doc and doc.endswith(".")
    runs = []
    for _ in range(2):
        system = scene(size=size, seed=1).build()
        planes = system.colliders[0]
        solver = pd.Verlet()
        dt = min(1e-3, 0.8 * system.max_stable_dt(solver))
        for _ in range(300):
            solver.step(system, dt)
        x = system.positions()
        d = np.einsum("nkj,kj->nk", x[:, None, :] - planes.points[None], planes.normals)
        assert d.min() >= -1e-6
        runs.append(np.concatenate([x, system.velocities()]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(scene(size=size, seed=1).build().positions(), scene(size=size, seed=2).build().positions())
