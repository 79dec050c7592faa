"""The 2-D interactive simulator (particledyn.sandbox): Create, Attach, Drag, Nail against oracles."""

import math

import numpy as np
import pytest

import particledyn as pd
from particledyn.sandbox import Sandbox

G = 9.81


def state_of(sb):
    """The system's phase-space state as a NumPy array (its own precision, no conversion)."""
    return sb.system.get_state().numpy()


# --- Create: free fall ------------------------------------------------------------------------------


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_created_particle_falls_with_g_symplectic_euler(precision):
    sb = Sandbox(gravity=G, drag=0.0, floor=None, substeps=10, precision=precision)
    i = sb.create(0.3, 2.0)
    frames = 30
    for _ in range(frames):
        sb.step_frame()
    n, h = frames * sb.substeps, sb.dt
    t = n * h
    assert sb.time == pytest.approx(t, rel=1e-12)
    x, y = sb.state()["positions"][i]
    # symplectic Euler under constant g: v_n = -g n h, y_n = y0 - g h^2 n (n + 1) / 2 (exact sum)
    tol = 1e-12 if precision == "float64" else 2e-6
    assert y == pytest.approx(2.0 - G * h * h * n * (n + 1) / 2, abs=tol)
    assert sb.state()["velocities"][i][1] == pytest.approx(-G * t, abs=tol * 10)
    # ... which is y0 - g t^2 / 2 to the integrator's first-order accuracy, g h t / 2
    assert abs(y - (2.0 - G * t * t / 2)) == pytest.approx(G * h * t / 2, rel=1e-3)
    assert x == pytest.approx(0.3, abs=tol)


def test_created_particle_falls_with_g_verlet_exactly():
    sb = Sandbox(gravity=G, drag=0.0, floor=None, solver="verlet", precision="float64")
    sb.create(0.0, 2.0)
    for _ in range(20):
        sb.step_frame()
    t = sb.time
    assert sb.state()["positions"][0][1] == pytest.approx(2.0 - G * t * t / 2, abs=1e-12)  # exact for constant g


def test_floor_stops_a_falling_particle():
    sb = Sandbox(gravity=G, floor=0.0, restitution=0.0)
    sb.create(0.0, 0.5)
    for _ in range(90):
        sb.step_frame()
    x, y = sb.state()["positions"][0]
    assert -1e-4 <= y < 1e-3 and abs(sb.state()["velocities"][0][1]) < 1e-2


# --- Attach -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_attach_rests_at_the_current_distance(precision):
    sb = Sandbox(gravity=0.0, drag=0.0, floor=None, precision=precision)
    pts = [(0.0, 1.0), (0.7, 1.2), (0.2, 1.9)]
    for p in pts:
        sb.create(*p)
    assert [sb.attach(0, 1), sb.attach(1, 2), sb.attach(2, 0, stiffness=500.0)] == [0, 1, 2]
    springs = next(f for f in sb.system.forces if isinstance(f, pd.Springs))
    want = [math.dist(pts[0], pts[1]), math.dist(pts[1], pts[2]), math.dist(pts[2], pts[0])]
    np.testing.assert_allclose(springs.rest_length, want, rtol=1e-6)
    x0 = np.array(sb.state()["positions"])
    for _ in range(60):
        sb.step_frame()
    tol = 1e-6 if precision == "float32" else 1e-13
    np.testing.assert_allclose(sb.state()["positions"], x0, atol=tol)
    assert sb.state()["springs"] == [[0, 1], [1, 2], [2, 0]]


def test_a_stretched_attachment_pulls_back_like_a_spring():
    sb = Sandbox(gravity=0.0, drag=0.0, floor=None, stiffness=50.0, damping=0.0, precision="float64")
    a, b = sb.create(0.0, 1.0), sb.create(1.0, 1.0)
    sb.nail(a)
    sb.attach(a, b)
    sb.drag(b, 1.5, 1.0)  # stretch it, then let go: it oscillates about x = 1 with omega = sqrt(k/m)
    for _ in range(120):
        sb.step_frame()
    sb.release()
    x_start = sb.state()["positions"][b][0]
    assert x_start > 1.05
    xs = []
    for _ in range(120):
        sb.step_frame()
        xs.append(sb.state()["positions"][b][0])
    assert min(xs) < 1.0 < max(xs)
    assert max(xs) <= max(x_start, 2.0 - min(xs)) + 1e-2  # no energy gained


# --- Nail -------------------------------------------------------------------------------------------------


def test_nail_keeps_a_particle_exactly_put_and_unnail_releases_it():
    sb = Sandbox(gravity=G, floor=None)
    a, b = sb.create(0.0, 2.0), sb.create(0.5, 2.0)
    sb.nail(a)
    sb.attach(a, b)  # the rebuild keeps the nail
    x0 = state_of(sb)[:3].copy()
    for _ in range(30):
        sb.step_frame()
    assert np.array_equal(state_of(sb)[:3], x0)
    assert sb.state()["nailed"] == [True, False]
    assert sb.toggle_nail(a) is False
    for _ in range(10):
        sb.step_frame()
    assert sb.state()["positions"][a][1] < 2.0 - 1e-3
    assert sb.toggle_nail(b) is True
    assert sb.state()["velocities"][b] == [0.0, 0.0]
    xb = state_of(sb)[3:6].copy()
    sb.step_frame()
    assert np.array_equal(state_of(sb)[3:6], xb)


# --- Drag ---------------------------------------------------------------------------------------------------


def test_drag_follows_the_damped_mouse_spring_and_release_stops_it():
    ks, kd, m = 40.0, 4.0, 1.0
    sb = Sandbox(gravity=0.0, drag=0.0, floor=None, mouse_stiffness=ks, mouse_damping=kd, mass=m,
                 precision="float64", substeps=20)
    sb.create(0.0, 1.0)
    other = sb.create(-1.0, 1.0)
    sb.drag(0, 1.0, 1.0)
    assert sb.state()["drag"] == {"particle": 0, "target": [1.0, 1.0]}
    w0, zeta = math.sqrt(ks / m), kd / (2.0 * math.sqrt(ks * m))
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    for _ in range(30):
        sb.step_frame()
        t = sb.time
        # underdamped oscillator from rest at distance 1: x(t) = 1 - e^{-zeta w0 t} (cos wd t + zeta w0/wd sin wd t)
        want = 1.0 - math.exp(-zeta * w0 * t) * (math.cos(wd * t) + zeta * w0 / wd * math.sin(wd * t))
        x, y = sb.state()["positions"][0]
        assert x == pytest.approx(want, abs=1e-2)
        assert y == pytest.approx(1.0, abs=1e-12)
    assert sb.state()["positions"][other] == [-1.0, 1.0]  # the mouse spring acts on one particle only
    sb.drag(0, 1.0, 2.0)  # moving the cursor pulls toward the new point
    sb.step_frame()
    assert sb.state()["velocities"][0][1] > 0.0
    sb.release()
    assert sb.state()["drag"] is None
    v = state_of(sb)[6:9].copy()
    for _ in range(10):
        sb.step_frame()
    assert np.array_equal(state_of(sb)[6:9], v)  # no force left: velocity constant, bit for bit


def test_drag_survives_a_rebuild():
    sb = Sandbox(gravity=0.0, drag=0.0, floor=None)
    sb.create(0.0, 1.0)
    sb.drag(0, 1.0, 1.0)
    sb.create(-1.0, 1.0)
    assert sb.state()["drag"] == {"particle": 0, "target": [1.0, 1.0]}
    sb.step_frame()
    assert sb.state()["positions"][0][0] > 0.0


# --- edits while running ------------------------------------------------------------------------------------


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_create_and_attach_while_running_preserve_the_state_bit_exactly(precision):
    sb = Sandbox(gravity=G, floor=0.0, precision=precision)
    for p in [(0.0, 2.0), (0.4, 2.0), (0.8, 2.1), (1.2, 1.9)]:
        sb.create(*p)
    sb.nail(0)
    for k in range(3):
        sb.attach(k, k + 1)
    solver, t0 = sb.solver, None
    for _ in range(20):
        sb.step_frame()
    before, t0, steps = state_of(sb), sb.time, sb.system.step_count
    n = 4
    j = sb.create(-1.0, 1.5, vx=0.5)
    after = state_of(sb)
    assert j == 4 and sb.solver is solver and sb.time == t0 and sb.system.step_count == steps
    assert np.array_equal(after[: 3 * n], before[: 3 * n])                # positions
    assert np.array_equal(after[3 * (n + 1) : 3 * (n + 1) + 3 * n], before[3 * n :])  # velocities
    assert after[3 * n : 3 * n + 3].tolist() == [-1.0, 1.5, 0.0]
    sb.step_frame()
    before = state_of(sb)
    sb.attach(3, j)
    assert np.array_equal(state_of(sb), before)
    assert sb.state()["nailed"] == [True, False, False, False, False]


def test_creating_a_particle_does_not_perturb_the_others():
    def chain():
        sb = Sandbox(gravity=G, floor=None)
        for p in [(0.0, 2.0), (0.4, 2.0), (0.8, 2.1)]:
            sb.create(*p)
        sb.nail(0)
        sb.attach(0, 1)
        sb.attach(1, 2)
        return sb

    plain, grown = chain(), chain()
    for k in range(40):
        if k == 10:
            grown.create(3.0, 3.0)  # unconnected: the chain must evolve bit for bit as without it
        plain.step_frame()
        grown.step_frame()
    assert np.array_equal(state_of(grown)[:9], state_of(plain)[:9])
    assert np.array_equal(state_of(grown)[12:21], state_of(plain)[9:])


def test_pick_finds_the_nearest_particle_within_the_radius():
    sb = Sandbox(gravity=0.0)
    assert sb.pick(0.0, 0.0) is None
    for p in [(0.0, 1.0), (0.3, 1.0), (1.0, 2.0)]:
        sb.create(*p)
    assert sb.pick(0.2, 1.01, radius=0.15) == 1
    assert sb.pick(0.1, 1.0, radius=0.15) == 0
    assert sb.pick(0.5, 1.5, radius=0.15) is None
    assert sb.pick(0.5, 1.5, radius=10.0) == 1


def test_clear_empties_the_scene():
    sb = Sandbox()
    sb.create(0.0, 1.0)
    sb.step_frame()
    sb.clear()
    assert sb.particle_count == 0 and sb.time == 0.0 and sb.state()["positions"] == []
    sb.step_frame()  # an empty scene only advances its clock
    assert sb.time == pytest.approx(sb.frame_dt)


def test_bad_edits_are_scene_errors():
    sb = Sandbox()
    with pytest.raises(pd.SceneError, match="particle 0 does not exist"):
        sb.nail(0)
    sb.create(0.0, 1.0)
    sb.create(1.0, 1.0)
    for call, match in [
        (lambda: sb.attach(0, 5), "particle 5 does not exist"),
        (lambda: sb.attach(1, 1), "particle 1 to itself"),
        (lambda: sb.attach(0, 1, stiffness=-1.0), "stiffness"),
        (lambda: sb.attach("a", 1), "must be an integer"),
        (lambda: sb.nail(-1), "particle -1 does not exist"),
        (lambda: sb.unnail(2), "particle 2 does not exist"),
        (lambda: sb.drag(7, 0.0, 0.0), "particle 7 does not exist"),
        (lambda: sb.drag(0, float("nan"), 0.0), "drag: x"),
        (lambda: sb.create(float("inf"), 0.0), "create: x"),
        (lambda: sb.create(0.0, 0.0, mass=0.0), "mass"),
    ]:
        with pytest.raises(pd.SceneError, match=match):
            call()
    assert sb.particle_count == 2 and sb.spring_count == 0  # nothing half-applied
    with pytest.raises(pd.SceneError, match="substeps"):
        Sandbox(substeps=0)
    with pytest.raises(pd.SceneError, match="mouse spring stiffness"):
        Sandbox(mouse_stiffness=-1.0)


def test_moving_the_cursor_invalidates_verlets_cached_acceleration():
    sb = Sandbox(gravity=G, drag=0.0, floor=None, solver="verlet", substeps=1)
    sb.create(0.0, 1.0)
    sb.drag(0, 1.0, 1.0)
    sb.step_frame()
    y1 = state_of(sb)
    sb.drag(0, -1.0, 3.0)
    sb.step_frame()
    # oracle: a fresh system and a fresh Verlet (no cache) from the same state and cursor
    b = pd.Builder()
    b.add_particle(y1[:3], y1[3:6])
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    b.add_force(pd.MouseSpring(sb.mouse.stiffness, sb.mouse.damping))
    ref = b.build()
    next(f for f in ref.forces if isinstance(f, pd.MouseSpring)).grab(0, (-1.0, 3.0, 0.0))
    ref.time = sb.time - sb.dt
    pd.Verlet().step(ref, sb.dt)
    assert np.array_equal(state_of(sb), ref.get_state().numpy())


# --- many at once, transactional edits, the one step loop, blow-ups ------------------------------------------


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_create_many_and_attach_many_equal_one_at_a_time(precision):
    pts = np.array([[0.0, 1.0], [0.4, 1.1], [0.9, 0.8], [1.3, 1.5]])
    vel = np.array([[0.1, 0.0], [0.0, -0.2], [0.3, 0.3], [0.0, 0.0]])
    pairs = [[0, 1], [1, 2], [2, 3], [3, 0]]
    one, many = (Sandbox(gravity=G, floor=0.0, precision=precision) for _ in range(2))
    for p, v in zip(pts, vel):
        one.create(p[0], p[1], v[0], v[1])
    for i, j in pairs:
        one.attach(i, j)
    assert many.create_many(pts, vel).tolist() == [0, 1, 2, 3]
    assert many.attach_many(pairs).tolist() == [0, 1, 2, 3]
    assert many.create_many(np.zeros((0, 2))).tolist() == [] and many.particle_count == 4
    # oracle: the same scene built one edit at a time, bit for bit, before and after stepping
    assert np.array_equal(state_of(many), state_of(one))
    springs = next(f for f in many.system.forces if isinstance(f, pd.Springs))
    np.testing.assert_allclose(springs.rest_length, [np.linalg.norm(pts[i] - pts[j]) for i, j in pairs], rtol=1e-6)
    for _ in range(20):
        one.step_frame()
        many.step_frame()
    assert np.array_equal(state_of(many), state_of(one))


def test_a_failed_edit_leaves_the_scene_as_it_was():
    sb = Sandbox(gravity=G, floor=None)
    sb.create_many([[0.0, 1.0], [0.5, 1.0]])
    sb.attach(0, 1)
    sb.step_frame()
    before, t = state_of(sb).copy(), sb.time
    for call, match in [
        (lambda: sb.create(1e39, 1.0), "beyond float32's range"),     # finite in float64, inf in float32
        (lambda: sb.create(0.0, 1.0, vy=-1e39), "beyond float32's range"),
        (lambda: sb.create_many([[0.0, 1.0], [np.nan, 1.0]]), "item 1 is not finite"),
        (lambda: sb.create_many([[0.0, 1.0, 2.0]]), "shape"),
        (lambda: sb.create_many([["a", "b"]]), "must be numbers"),
        (lambda: sb.create_many([[0.0, 1.0]], masses=[-1.0]), "mass of particle 0"),
        (lambda: sb.attach_many([[0, 1], [1, 1]]), "particle 1 to itself"),
        (lambda: sb.attach_many([[0, 1], [1, 2]]), "particle 2 does not exist"),
        (lambda: sb.attach_many([[0.0, 1.0]]), "must be an integer"),
    ]:
        with pytest.raises(pd.SceneError, match=match):
            call()
        assert sb.particle_count == 2 and sb.spring_count == 1 and sb.time == t
        assert np.array_equal(state_of(sb), before)
    sb.create(1.0, 1.0)  # and it still grows afterwards
    assert sb.particle_count == 3 and np.array_equal(state_of(sb)[:6], before[:6])


def test_indices_and_radii_are_not_coerced():
    sb = Sandbox()
    sb.create_many([[0.0, 1.0], [1.0, 1.0]])
    for call, match in [
        (lambda: sb.nail(1.5), "must be an integer"),     # never silently particle 1
        (lambda: sb.nail(1.0), "must be an integer"),
        (lambda: sb.nail(True), "must be an integer"),
        (lambda: sb.drag("0", 0.0, 0.0), "must be an integer"),
        (lambda: sb.pick(0.0, 1.0, radius=-0.5), "radius must be >= 0"),
        (lambda: sb.create(True, 1.0), "create: x must be a number"),
    ]:
        with pytest.raises(pd.SceneError, match=match):
            call()
    assert sb.state()["nailed"] == [False, False]
    sb.nail(np.int64(1))
    assert sb.state()["nailed"] == [False, True]


def test_a_frame_is_one_system_run_of_substeps(monkeypatch):
    sb = Sandbox(gravity=G, floor=None, substeps=7)
    sb.create(0.0, 1.0)
    calls = []
    run = sb.system.run
    monkeypatch.setattr(sb.system, "run", lambda solver, dt, steps: (calls.append((solver, dt, steps)),
                                                                     run(solver, dt, steps)))
    sb.step_frame()
    sb.step_frame()
    assert calls == [(sb.solver, sb.dt, 7)] * 2
    assert sb.system.step_count == 14 and sb.frame == 2


@pytest.mark.parametrize("solver", ["symplectic-euler", "rk4"])  # the fast path and the Witkin loop
def test_a_blow_up_restores_the_start_of_the_frame(solver):
    sb = Sandbox(gravity=0.0, floor=None, precision="float64", solver=solver)
    a, b = sb.create(0.0, 1.0), sb.create(0.5, 1.0)
    sb.attach(a, b, stiffness=1e9)
    sb.drag(b, 2.0, 1.0)  # omega dt ~ 75: far past symplectic Euler's limit of 2 and RK4's of 2.8
    before, t, steps, frame = state_of(sb).copy(), sb.time, sb.system.step_count, sb.frame
    with pytest.raises(pd.InstabilityError, match="blew up"):
        for _ in range(50):
            sb.step_frame()
            before, t, steps, frame = state_of(sb).copy(), sb.time, sb.system.step_count, sb.frame
    # oracle: the state, clock and counters of the last frame that finished
    assert np.all(np.isfinite(state_of(sb))) and np.array_equal(state_of(sb), before)
    assert (sb.time, sb.system.step_count, sb.frame) == (t, steps, frame)
    assert all(math.isfinite(c) for p in sb.state()["positions"] for c in p)
