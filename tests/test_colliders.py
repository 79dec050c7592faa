"""Colliders ("Bouncing off the Walls") against closed forms, invariants and a NumPy oracle.

Oracles: apex heights e^(2k) H0 and rest time sqrt(2 H0/g)(1+e)/(1-e) of a bouncing ball; e^2 of the
normal energy kept by a bounce; Coulomb stopping distance v^2/(2 mu g) (any mu, dt, solver) and the
ramp laws x = 1/2 g (sin th -+ mu cos th) t^2; monotone position while friction stops a particle;
containment in a closed box and no speed gained; frictionless contact leaves tangential momentum
alone; the notes' contact rule F' = F_T and the friction response written in NumPy; invariance of
the response under the solver's other evaluations; the fused terms against the reference kernels.
"""

import linecache
import math

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.scenes.contact import bouncing_balls, cloth_drop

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


def closed_box(speed, rotated, precision, n=48, seed=0, device="cpu"):
    """A 1 m box (six planes, restitution 1, 0.5 and 0.9 by axis; rotated and shifted or not), with n
    particles inside at ``speed`` in random directions, under gravity."""
    rng = np.random.default_rng(seed)
    frame = np.linalg.qr(rng.normal(size=(3, 3)))[0] if rotated else np.eye(3)
    centre = np.array([0.3, -0.2, 0.1]) if rotated else np.full(3, 0.5)
    directions = rng.normal(size=(n, 3))
    b = pd.Builder()
    b.add_particles(centre + rng.uniform(-0.49, 0.49, (n, 3)) @ frame.T,
                    speed * directions / np.linalg.norm(directions, axis=1)[:, None])
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    for axis, e in enumerate((1.0, 0.5, 0.9)):
        for sign in (1.0, -1.0):
            normal = sign * frame[:, axis]
            b.add_plane(centre - 0.5 * normal, normal, restitution=e)
    return b.build(device=device, precision=precision)


@pytest.mark.parametrize("name", SOLVERS)
def test_closed_box_holds_at_any_speed_and_dt(name, precision):
    # At 1e6 m/s a particle between a floor and a ceiling 1 m apart ended ~992 m below the
    # floor. No particle ends a step outside any of the six planes, at up to 1e9 m/s (1e8 m a step:
    # thousands of bounces, beyond what the sweeps follow, so the clamp holds it), and none gains
    # speed beyond what gravity gives. Distances are measured in float64 against the planes as the
    # kernels hold them (in the system's precision). The bound: 0 for axis-aligned planes; for a
    # rotated box the rounding band the sweeps accept, 0.01 contact_distance (1e-7 m), plus two
    # roundings of a coordinate of the 1 m box.
    for rotated in (False, True):
        for speed in (1.0, 1e3, 1e6, 1e9):
            for dt in (1e-3, 1 / 60, 0.1):
                system = closed_box(speed, rotated, precision)
                planes = system.colliders[0]
                points = planes._points.numpy().astype(np.float64)
                normals = planes._normals.numpy().astype(np.float64)
                bound = 0.01 * planes.contact_distance + 2 * np.finfo(precision).eps if rotated else 0.0
                solver = pd.make_solver(name)
                for step in range(1, 5):
                    solver.step(system, dt)
                    x = system.positions().astype(np.float64)
                    d = np.einsum("nkj,kj->nk", x[:, None, :] - points[None], normals)
                    where = f"rotated = {rotated}, {speed:g} m/s, dt = {dt:.4g}, step {step}"
                    assert d.min() >= -bound, (where, d.min())
                    speeds = np.linalg.norm(system.velocities(), axis=1)
                    assert speeds.max() <= (speed + G * step * dt) * (1 + 1e-5), where


# --- resting contact -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SOLVERS)
def test_particle_on_the_floor_stays_exactly_at_rest(name, precision, device):
    start = np.array([0.3, -0.37, 0.2])
    system = one_particle(start, planes=[((5.0, -0.37, 1.0), (0, 1, 0), 0.5, 0.0)], precision=precision,
                          device=device)
    # 2.5 s: exact rest is a fixed point (each step gives back the start's bits, so every later step
    # repeats the first); 100 steps also let the adaptive solvers' step controllers reach their largest step
    x, v = run(system, pd.make_solver(name), 0.025, 100)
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


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_friction_stops_a_particle_without_turning_it_back(name, precision):
    # 5 cm/s on a floor with mu = 1 and dt = 1/60 s ended at -1.9 mm under symplectic
    # Euler (the answer is +0.127 mm), and metres behind its start at mu = 1e6. The particle
    # stops after v^2 / (2 mu g) for every mu, dt and solver, and never moves backwards.
    v0, direction = 0.05, np.array([0.6, 0.0, 0.8])
    rtol = 1e-5 if precision == "float32" else 1e-9
    for mu in (0.1, 1.0, 1.0e6):
        stop, t_stop = v0**2 / (2 * mu * G), v0 / (mu * G)
        for dt in (1e-3, 1 / 60, 0.1):
            system = one_particle((0.0, 0.0, 0.0), v0 * direction, planes=[((0, 0, 0), (0, 1, 0), 0.5, mu)],
                                  precision=precision)
            steps = math.ceil(t_stop / dt) + 3
            x, v = run(system, pd.make_solver(name), dt, steps)
            along = x[:, 0] @ direction
            where = f"mu = {mu}, dt = {dt:.4g}"
            assert np.all(np.diff(np.concatenate([[0.0], along])) >= 0.0), where  # never backwards
            assert along.max() <= stop * (1 + rtol), where  # never past the stop
            assert along[-1] == pytest.approx(stop, rel=rtol), where
            np.testing.assert_allclose(x[-1, 0, [0, 2]] / along[-1], [0.6, 0.8], rtol=rtol)  # straight
            assert not x[:, 0, 1].any(), where  # on the floor throughout
            assert not v[math.ceil(t_stop / dt) - 1 :].any(), where  # still from the step it stops in
    if name == "symplectic-euler":
        system = one_particle((0.0, 0.0, 0.0), (v0, 0.0, 0.0), planes=[((0, 0, 0), (0, 1, 0), 0.5, 1.0)])
        x, _ = run(system, pd.SymplecticEuler(), 1 / 60, 60)
        assert x[-1, 0, 0] == pytest.approx(1.2742e-4, rel=1e-4)  # the case: +0.127 mm


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("theta,mu", [(0.3, 0.5), (0.5, 0.2)])
def test_thrown_up_a_ramp_it_stops_then_stays_or_slides_back(name, theta, mu):
    # Up the slope it decelerates at g (sin th + mu cos th) and stops after v^2 / (2 g (sin th + mu cos th));
    # then static friction holds it (tan th <= mu) or it slides back at g (sin th - mu cos th).
    v0, dt = 1.5, 1 / 60
    normal, down = tilted(theta)
    up = -down
    system = one_particle((0.0, 0.0, 0.0), v0 * up, planes=[((0, 0, 0), normal, 0.5, mu)])
    decel = G * (math.sin(theta) + mu * math.cos(theta))
    t_stop, stop = v0 / decel, v0**2 / (2 * decel)
    steps = math.ceil(2 * t_stop / dt)
    x, v = run(system, pd.make_solver(name), dt, steps)
    along, off = x[:, 0] @ up, x[:, 0] @ normal
    t = dt * np.arange(1, steps + 1)
    back = max(G * (math.sin(theta) - mu * math.cos(theta)), 0.0)
    expected = np.where(t < t_stop, v0 * t - 0.5 * decel * t * t, stop - 0.5 * back * (t - t_stop) ** 2)
    tol = decel * t_stop * dt if name in FIRST_ORDER else 1e-9  # first order: their own error while sliding
    np.testing.assert_allclose(along, expected, atol=tol)
    assert np.abs(off).max() < 1e-12
    rising = t < t_stop
    assert np.all(np.diff(along[rising]) >= 0.0) and along.max() <= stop + tol  # never past the stop
    if back == 0.0:
        stopped = np.flatnonzero(t >= t_stop)
        # held for good: exactly still (after one step that settles the stop onto the tilted plane's rounding)
        assert not v[stopped].any() and np.all(x[stopped[1:]] == x[-1])
    else:
        assert np.all(np.diff(along[~rising]) <= 0.0) and v[-1] @ down > 0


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


@pytest.mark.parametrize("name", [n if n in ("symplectic-euler", "verlet") else pytest.param(n, marks=pytest.mark.slow)
                                  for n in CLOTH])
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


# --- the contact force and the friction response against NumPy ------------------------------------


def contact_reference(x, v, f, points, normals, eps, eps_v):
    """The notes' contact force for each plane in turn: F' = F_T on the wall, moving along it, pushed in."""
    f = f.copy()
    for p, n in zip(points, normals):
        fn = f @ n
        on = ((x - p) @ n < eps) & (np.abs(v @ n) < eps_v) & (fn < 0)
        f = np.where(on[:, None], f - fn[:, None] * n, f)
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
    b.add_plane((0, 0, 0), normals[0], friction=0.02)
    b.add_plane((0, 0, 0), normals[1], friction=2.0)  # friction acts in the response, not here
    system = b.build(device=device, precision=precision)
    planes = system.colliders[0]
    m = system.masses
    xs, vs = system.positions(), system.velocities()
    f = np.broadcast_to(m[:, None] * np.array([0.3, -G, 0.1]), (n, 3))
    expected = contact_reference(xs.astype(np.float64), vs.astype(np.float64), f, planes.points, planes.normals,
                                 planes.contact_distance, planes.contact_speed)
    vdot = system.deriv_eval().numpy().reshape(2, n, 3)[1]
    tol = 1e-5 if precision == "float32" else 1e-12
    np.testing.assert_allclose(vdot, expected / m[:, None], atol=tol * G, rtol=tol)
    touching = (np.abs(expected - f) > 1e-3).any(axis=1)
    assert 50 < touching.sum() < n  # the test exercises contact and free particles


def friction_reference(x_on, v_on, x0_on, v0, a0, n, c, dt):
    """Coulomb friction over a step at rest on a plane (docs/collisions.md), in NumPy, per particle [k, 3]."""
    dot = lambda a, b: np.einsum("ij,ij->i", a, b)[:, None]
    v0_t, a_t = v0 - dot(v0, n) * n, a0 - dot(a0, n) * n
    s0, pull = np.linalg.norm(v0_t, axis=1)[:, None], np.linalg.norm(a_t, axis=1)[:, None]
    u = v0_t / np.where(s0 > 0, s0, 1.0)
    decel = c - dot(a_t, u)
    stops = (s0 > 0) & (decel > 0) & (s0 <= decel * dt)
    t_s = s0 / np.where(decel > 0, decel, 1.0)
    x_stop = x0_on + 0.5 * t_s * (v0_t + t_s * (a_t - dot(a_t, u) * u))
    w = a_t / np.where(pull > 0, pull, 1.0)
    r = dt - t_s
    held = pull <= c
    mid = v0_t + 0.5 * dt * a_t
    mid = mid / np.where(np.linalg.norm(mid, axis=1)[:, None] > 0, np.linalg.norm(mid, axis=1)[:, None], 1.0)
    x = np.where(stops, np.where(held, x_stop, x_stop + 0.5 * (pull - c) * r * r * w),
                 np.where((s0 == 0) & held, x0_on, x_on - 0.5 * c * dt * dt * mid))
    v = np.where(stops, np.where(held, 0.0, (pull - c) * r * w),
                 np.where((s0 == 0) & held, 0.0, v_on - c * dt * mid))
    kind = np.where(stops[:, 0], np.where(held[:, 0], "stops", "stops, slides on"),
                    np.where(((s0 == 0) & held)[:, 0], "held", "slides"))
    return x, v, kind


def test_friction_response_matches_numpy(device, precision):
    # Particles at rest on a tilted floor, each with its own start velocity along it and applied
    # acceleration (pushed in, pulled along at up to twice what friction holds), after a
    # frictionless step of the solver; the response applies Coulomb friction over the step.
    rng = np.random.default_rng(11)
    k, dt, mu = 600, 0.02, 0.6
    normal, _ = tilted(0.25)
    tangent = lambda a: a - (a @ normal)[:, None] * normal
    x0 = tangent(rng.uniform(-1, 1, (k, 3)))
    a0 = tangent(rng.normal(0, 1, (k, 3)))
    push = rng.uniform(1.0, 15.0, (k, 1))
    a0 *= rng.uniform(0.0, 2.0, (k, 1)) * mu * push / np.linalg.norm(a0, axis=1)[:, None]
    a0 -= push * normal
    v0 = tangent(rng.normal(0, 1, (k, 3))) * rng.choice([0.0, 0.02, 0.1, 0.5], (k, 1))
    x1, v1 = x0 + v0 * dt + 0.5 * tangent(a0) * dt * dt, v0 + tangent(a0) * dt  # a frictionless step
    b = pd.Builder()
    b.add_particles(x1, v1)
    b.add_plane((0, 0, 0), normal, friction=mu)
    system = b.build(device=device, precision=precision)
    cast = lambda a: wp.array(a.astype(precision), dtype=system.precision.vec3, device=device)
    system.colliders[0].respond(system, cast(x0), cast(v0), cast(a0), dt)
    as_stored = lambda a: a.astype(precision).astype(np.float64)
    x0s, v0s, a0s, x1s, v1s = (as_stored(a) for a in (x0, v0, a0, x1, v1))
    ns = system.colliders[0]._normals.numpy().astype(np.float64)[:1]
    on = lambda a: a - (a @ ns[0])[:, None] * ns[0]  # the plane is through the origin
    c = -mu * (a0s @ ns[0])[:, None]
    x_ref, v_ref, kind = friction_reference(on(x1s), on(v1s), on(x0s), v0s, a0s, ns, c, dt)
    tol = 2e-5 if precision == "float32" else 1e-11
    np.testing.assert_allclose(system.positions(), x_ref, atol=tol, rtol=tol)
    np.testing.assert_allclose(system.velocities(), v_ref, atol=tol, rtol=tol)
    still = kind == "held"
    np.testing.assert_array_equal(system.velocities()[still | (kind == "stops")], 0.0)  # exactly still
    assert set(kind) == {"stops", "stops, slides on", "held", "slides"}, np.unique(kind, return_counts=True)
    assert min(np.unique(kind, return_counts=True)[1]) >= 10


# --- the collider interface: the response works from the start of the step; fused terms -------------


def contact_scene(device, precision, n=300, seed=5):
    """Particles near a floor, a tilted wall and a ceiling (on them, just off them, behind them, far),
    at rest, slow and fast, some nailed; gravity and a sideways pull; friction on every plane."""
    rng = np.random.default_rng(seed)
    wall, _ = tilted(1.2)
    planes = [((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ((0.8, 0.0, 0.0), -wall), ((0.0, 2.0, 0.0), (0.0, -1.0, 0.0))]
    x = rng.uniform(-1, 1, (n, 3)) + np.array([0.0, 1.0, 0.0])
    which = rng.integers(0, 3, n)
    gap = rng.choice([-3e-5, -5e-6, 0.0, 5e-6, 3e-5, 0.3], n)
    for k, (p, nrm) in enumerate(planes):
        sel = which == k
        x[sel] -= np.outer((x[sel] - p) @ np.asarray(nrm) - gap[sel], nrm)
    v = rng.normal(0, 1, (n, 3)) * rng.choice([0.0, 1e-4, 0.05, 3.0], (n, 1))
    b = pd.Builder()
    b.add_particles(x, v, rng.uniform(0.5, 2.0, n))
    b.nail(np.arange(0, n, 17))
    b.add_force(pd.Gravity((0.4, -G, -0.2)))
    for (p, nrm), e, mu in zip(planes, (0.5, 0.9, 0.2), (0.6, 0.1, 2.0)):
        b.add_plane(p, nrm, restitution=e, friction=mu)
    return b.build(device=device, precision=precision), rng


def test_response_does_not_depend_on_the_last_evaluation(device, precision):
    # The response reads the start of the step (x0, v0, a0) and the state after it, nothing a
    # solver's evaluations leave behind: the same inputs give the same bits whatever was evaluated
    # last (another state, contact forces, the accumulator full of NaN).
    system, rng = contact_scene(device, precision)
    planes, dt, n = system.colliders[0], 0.01, system.particle_count
    vec = lambda a: wp.array(a.astype(precision), dtype=system.precision.vec3, device=device)
    x0, v0 = vec(system.positions()), vec(system.velocities())
    a0 = system.applied_acceleration(x0, v0, 0.0, wp.empty_like(x0))
    end = np.concatenate([system.positions() + rng.normal(0, 0.02, (n, 3)), system.velocities()
                          + rng.normal(0, 0.5, (n, 3))])
    others = [system.get_state(), wp.array(rng.normal(0, 3, 6 * n).astype(precision), device=device)]
    results = []
    for before in [None, *others, "nan"]:
        if before == "nan":
            system.forces_accumulated.fill_(float("nan"))
        elif before is not None:
            system.deriv_eval(before, 0.37)
        system.set_state(end)
        planes.respond(system, x0, v0, a0, dt)
        results.append(system.get_state().numpy())
    for got in results[1:]:
        np.testing.assert_array_equal(got, results[0])
    assert not np.array_equal(results[0], end.astype(precision).reshape(-1))  # it did respond

    # The same through whole steps: a solver whose last evaluation is somewhere else entirely
    class Detour(pd.SymplecticEuler):
        def advance(self, system, dt):
            super().advance(system, dt)
            system.deriv_eval(others[1], 12.0)

    runs = []
    for solver in (pd.SymplecticEuler(), Detour()):
        system, _ = contact_scene(device, precision)
        x, v = run(system, solver, dt, 30)
        runs.append(np.concatenate([x, v]))
    np.testing.assert_array_equal(runs[0], runs[1])


def through_term(term, state, body, tag):
    """A kernel that takes ``term``'s parameters first (their names and Warp types, from the Term),
    then ``state`` arguments, and runs ``body`` (which calls ``term_func({params}, ...)``): the way a
    generated fast-path kernel calls the term."""
    names = {"wp": wp, "term_func": term.func}
    signature = []
    for k, prm in enumerate(term.params):
        names[f"T{k}"] = prm.dtype
        signature.append(f"{prm.name}: T{k}")
    for k, (arg, dtype) in enumerate(state):
        names[f"S{k}"] = dtype
        signature.append(f"{arg}: S{k}")
    params = ", ".join(prm.name for prm in term.params)
    source = (f"@wp.kernel\ndef through_{tag}({', '.join(signature)}):\n    i = wp.tid()\n"
              + body.format(params=params))
    filename = f"<test_colliders-{tag}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {**names, "__name__": f"test_colliders_through_{tag}"}
    exec(compile(source, filename, "exec"), namespace)
    return namespace[f"through_{tag}"]


def test_fused_terms_call_the_reference_physics_bit_for_bit(device, precision):
    # Planes.fused_terms hands the fast path the same @wp.func s the reference kernels call: a kernel
    # that calls them through the Terms (parameters in the Terms' order and types) gives the same bits.
    system, rng = contact_scene(device, precision)
    planes, n, p = system.colliders[0], system.particle_count, system.precision
    terms = planes.fused_terms(system)
    assert set(terms) == {"contact", "respond"}
    assert terms["contact"].kind == "contact" and terms["respond"].kind == "respond"
    assert terms["contact"].func is pd.kernels.colliders.planes_contact
    assert terms["respond"].func is pd.kernels.colliders.planes_respond
    for term in terms.values():
        assert len({prm.name for prm in term.params}) == len(term.params)
    vecs, scalars = wp.array(dtype=p.vec3), wp.array(dtype=p.scalar)
    vec = lambda a: wp.array(a.astype(precision), dtype=p.vec3, device=device)
    x, v = system.x, system.v
    tag = f"{precision}_{str(device).replace(':', '')}"

    f = vec(system.masses[:, None] * np.array([0.4, -G, -0.2]) + rng.normal(0, 2, (n, 3)))
    contact = through_term(terms["contact"], [("x", vecs), ("v", vecs), ("f", vecs), ("inv_mass", scalars),
                                              ("free", scalars), ("f_out", vecs)],
                           "    f_out[i] = term_func({params}, i, x[i], v[i], f[i], inv_mass[i], free[i])\n", f"contact_{tag}")
    fused = wp.empty_like(f)
    wp.launch(contact, dim=n, inputs=[*(prm.value for prm in terms["contact"].params), x, v, f, system.inv_mass,
                                      system.free, fused], device=device)
    reference = wp.clone(f)
    planes.apply_contact(system, x, v, 0.0, reference)
    np.testing.assert_array_equal(fused.numpy(), reference.numpy())
    assert not np.array_equal(reference.numpy(), f.numpy())

    dt = 0.02
    x0, v0 = wp.clone(x), wp.clone(v)
    a0 = system.applied_acceleration(x0, v0, 0.0, wp.empty_like(x0))
    end = np.concatenate([system.positions() + rng.normal(0, 0.05, (n, 3)),
                          system.velocities() + rng.normal(0, 1.0, (n, 3))])
    system.set_state(end)
    respond = through_term(terms["respond"], [("x0", vecs), ("v0", vecs), ("a0", vecs), ("x", vecs), ("v", vecs),
                                              ("free", scalars), ("dt", p.scalar), ("x_out", vecs), ("v_out", vecs)],
                           "    xi, vi = term_func({params}, i, x0[i], v0[i], a0[i], x[i], v[i], free[i], dt)\n"
                           "    x_out[i] = xi\n    v_out[i] = vi\n", f"respond_{tag}")
    x_f, v_f = wp.empty_like(x0), wp.empty_like(x0)
    wp.launch(respond, dim=n, inputs=[*(prm.value for prm in terms["respond"].params), x0, v0, a0, system.x,
                                      system.v, system.free, p.scalar(dt), x_f, v_f], device=device)
    planes.respond(system, x0, v0, a0, dt)
    np.testing.assert_array_equal(x_f.numpy(), system.positions())
    np.testing.assert_array_equal(v_f.numpy(), system.velocities())
    assert not np.array_equal(system.positions(), end[:n].astype(precision))


@pytest.mark.parametrize("name", ["symplectic-euler", "verlet"])
def test_fast_path_with_planes_matches_the_reference_step(name, device, precision):
    # system.run composes the planes' terms into the fused step kernels: the same bits as the Witkin
    # loop (solver.step), bouncing, resting, sliding with friction and clamped in a box at 1e6 m/s.
    scenes = [lambda: contact_scene(device, precision)[0], lambda: closed_box(1e6, True, precision, device=device),
              lambda: one_particle((0, 0, 0), (0.05, 0, 0), planes=[((0, 0, 0), (0, 1, 0), 0.5, 1.0)],
                                   precision=precision, device=device)]
    for make in scenes:
        fast, reference = make(), make()
        solver = pd.make_solver(name)
        if hasattr(fast, "stepper"):
            assert fast.stepper(solver, 1e-3).fused
        fast.run(solver, 1e-3, 120)
        step = pd.make_solver(name)
        for _ in range(120):
            step.step(reference, 1e-3)
        np.testing.assert_array_equal(fast.positions(), reference.positions())
        np.testing.assert_array_equal(fast.velocities(), reference.velocities())


def test_collider_protocol_is_written_down():
    # Planes is a Collider; a collider needs only respond (and may add contact forces and fused terms)
    assert issubclass(pd.Planes, pd.Collider) and "Collider" in pd.__all__
    base = pd.Collider()
    assert base.bind(None) is not base and base.fused_terms(None) is None
    with pytest.raises(NotImplementedError):
        base.respond(None, None, None, None, 0.01)
    assert pd.Planes().fused_terms(one_particle((0, 1, 0))) == {} and not pd.Planes().plane_count
    for bad in (0, -1, 2.5, True, "4"):
        with pytest.raises(pd.SceneError, match="sweeps"):
            pd.Planes(sweeps=bad)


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
        launched.append(kernel.func.__module__)  # (the file the kernel is written in)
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
