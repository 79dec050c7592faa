"""The fast path (``system.run``) against the reference path (``solver.step`` in a loop: the Witkin loop).

Oracle: the reference path itself, run on a second copy of the same scene. Where the two paths do
the same floating-point operations in the same order the states must be equal bit for bit
(:func:`assert_same`); where they sum the same forces in another order they must agree to
rounding (:func:`assert_close`, the bound in units of the precision's eps, stated there).

Which scenes are bit-equal (on the CPU), and why:

- :func:`cloth_scene` (springs, incl. a zero rest length and coincident ends, nails, a hand-written
  force with only ``apply``, gravity, drag, wind, attractor, vortex, a generic and an annotated user
  field): springs come first in a system's force list, so the fast path's sum (the springs'
  scatter pass, then the external force, then the particle terms in force order) is the
  reference's sum, term for term.
- :func:`cloth_scene` with ``every=True`` adds angle springs and a mouse spring (and drops the
  hand-written force): on the CPU these
  are scatter terms too, interleaved with the springs element by element in one pass (spring 0,
  angle 0, mouse, spring 1, angle 1, ...), where the reference sums each force whole; on CUDA the
  angle springs' gather starts from zero where the reference's CSR gather starts from the forces
  already accumulated. Same forces, other association: equal to rounding.

On CUDA every comparison with the reference is to rounding (the compiler may contract a multiply and
an add into an FMA differently in a fused kernel than in the reference's separate kernels);
determinism and graph replay against eager stepping stay bit for bit there. The every-force scene
has no force with only ``apply``, so its runs replay captured graphs (on the CPU too); the cloth
scene's hand-written force keeps it eager.

Kernel compile cost: every distinct (force set, solver, precision) compiles kernel modules, so the
tests share two cloth scenes (16 particles, tens of steps) across every solver, and one Field object
per user function (FIELDS); the watchdog tests (tests/test_fastpath_watchdog.py) reuse them.
"""

import math
from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd

def _has_fused_step(cls) -> bool:
    """Whether the stepper runs ``cls`` on its fast path (asked of a stepper on one falling particle)."""
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0]])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(device="cpu").stepper(cls(), 1e-3).fused


#: The solvers with a fused step (their fast path is generated kernels), as the stepper says of each
#: registered solver (test_the_fused_solvers_are_those_the_stepper_fuses): written out, so that
#: collecting this file (in every test process) compiles nothing.
FUSED = ["euler", "midpoint", "rk4", "symplectic-euler", "verlet", "implicit-euler"]
#: Every other registered solver: ``system.run`` falls back to its ``step`` (today RK45).
OTHERS = [name for name in pd.SOLVERS if name not in FUSED]
#: The fused solvers with a finite stability limit (a dt past it blows up; the pre-flight refuses it).
LIMITED = [name for name in FUSED if math.isfinite(pd.SOLVERS[name].stability_limit)]
#: Options that keep the adaptive solvers' internal steps few in float32.
OPTIONS = {"rk45": dict(rtol=1e-4, atol=1e-6), "dop853": dict(rtol=1e-4, atol=1e-6)}
#: dt [s] of the equivalence tests: 0.42 of the symplectic limit, 0.28 of RK4's on the cloth scenes.
DT = 2.0e-3
#: Steps per equivalence run.
STEPS = 30
#: Rounding bound, in eps of the precision times the largest state component (>= 1): measured
#: differences of the every-force scene after 30 steps are <= 20 eps (float32) and <= 12 eps
#: (float64) on this 2-core CPU.
ULPS = 256


def make_solver(name):
    return pd.make_solver(name, **OPTIONS.get(name, {}))


def test_the_fused_solvers_are_those_the_stepper_fuses():
    assert FUSED == [name for name, cls in pd.SOLVERS.items() if _has_fused_step(cls)]


def other_solvers():
    """OTHERS, and DOP853 (skipped until it is registered)."""
    names = [pytest.param(n) for n in OTHERS]
    if "dop853" not in pd.SOLVERS:
        names.append(pytest.param("dop853", marks=pytest.mark.skip(reason="DOP853 is not in pd.SOLVERS yet")))
    return names


# --- scene parts: a force with only `apply` (the external path) and two user fields ----------------


# f_i = c (1 + y_i) (sin 7t, cos 3t, 0) - c (0, 0, v_i.z); NaN on particle `poison` from t >= nan_after
@wp.kernel
def push_forces(
    x: wp.array(dtype=Any),
    v: wp.array(dtype=Any),
    t: Any,
    c: Any,
    nan_after: Any,
    poison: int,
    # out:
    f_out: wp.array(dtype=Any),
):
    i = wp.tid()
    xi = x[i]
    s = c * (type(t)(1.0) + xi[1])
    f = type(xi)(s * wp.sin(type(t)(7.0) * t), s * wp.cos(type(t)(3.0) * t), -c * v[i][2])
    if i == poison and t >= nan_after:
        f = f * type(t)(wp.nan)
    f_out[i] = f_out[i] + f


class Push(pd.Force):
    """A hand-written force with only ``apply`` (no fused terms): position-, velocity- and
    time-dependent, so a wrong state or stage time in the fast path's external call shows.

    Args:
        c: Strength [N]. nan_after: From this time [s] on, particle ``poison`` gets a NaN force
            (a deterministic blow-up for the watchdog tests).
    """

    name = "push"

    def __init__(self, c=0.05, nan_after=math.inf, poison=1):
        # (private: the builder refuses public float attributes beyond the precision's range, inf too)
        self.c, self._nan_after, self._poison = float(c), float(nan_after), int(poison)

    def apply(self, system, x, v, t, f_out):
        wp.launch(push_forces, dim=system.particle_count,
                  inputs=[x, v, system.scalar(t), system.scalar(self.c), system.scalar(self._nan_after), self._poison],
                  outputs=[f_out], device=system.device)


# A generic field (runs in the system's precision): f = (0, 0, 0.05 sin 5t) - 0.01 v
@wp.func
def gust(x: Any, v: Any, t: Any):
    return type(x)(type(t)(0.0), type(t)(0.0), type(t)(0.05) * wp.sin(type(t)(5.0) * t)) - type(t)(0.01) * v


# A field written for float32 (cast in a float64 system): f = 0.02 (y, 0, -x)
@wp.func
def twist(x: wp.vec3, v: wp.vec3, t: float):
    return wp.vec3(0.02 * x[1], 0.0, -0.02 * x[0])


#: The user fields of every cloth scene: one Field object each, shared, so that every cloth scene
#: composes to the same generated code (a new Field object of the same function gets its own code
#: and compiles every fused kernel again: test_new_field_objects_of_one_function_share_generated_code).
FIELDS = (pd.Field(gust), pd.Field(twist))

MOUSE_PARTICLE, MOUSE_TARGET = 4, (0.15, 0.9, 0.1)


def cloth_scene(device="cpu", precision="float32", *, every=False, push=None):
    """A 3 x 3 cloth (structural, shear, bend springs; two corners nailed) with extra particles: two
    at the same point joined by a spring of rest 0.05 (coincident ends), zero-rest-length springs, an
    infinite-mass nailed anchor, a light nailed particle (15) that would set a smaller dt limit if
    unnailed; gravity, drag, wind, attractor, vortex and two user fields. 16 particles, 41 springs.

    ``every=False``: also a hand-written force with only ``apply`` (``push``, default ``Push()``, the
    first user force), which keeps the scene out of graph capture. ``every=True``: instead angle
    springs and a mouse spring holding particle 4 (every built-in force; graph-captured)."""
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.1, origin=(0.0, 1.0, 0.0), mass=0.02, stiffness=200.0, damping=0.05)
    b.nail([g[0, 0], g[0, 2]])
    c = b.add_particles([[0.5, 1.0, 0.0], [0.5, 1.0, 0.0]], None, 0.02)
    b.add_spring(c[0], c[1], 50.0, 0.02, rest_length=0.05)   # coincident ends, pushed apart
    b.add_spring(g[2, 2], c[0], 50.0, 0.02)
    z = b.add_particles([[0.3, 0.8, 0.1]], [[0.1, 0.0, -0.2]], 0.03)
    b.add_spring(g[2, 1], z[0], 80.0, 0.1, rest_length=0.0)    # zero rest length, damped
    b.add_spring(c[1], z[0], 30.0, 0.0, rest_length=0.0)       # zero rest length, undamped
    anchor = b.add_particle((0.0, 1.2, 0.3), mass=math.inf)
    b.nail(anchor)
    b.add_spring(anchor, g[1, 0], 40.0, 0.05)
    p = b.add_particles([[0.6, 0.9, 0.2], [0.7, 0.9, 0.2]], [[0.0, 0.3, 0.0], [0.0, 0.0, 0.0]], [0.01, 0.04])
    b.add_spring(p[0], p[1], 60.0, 0.01)
    light = b.add_particle((0.1, 0.9, 0.1), mass=1.0e-4)  # nailed; unnailed, it sets a smaller dt limit
    b.nail(light)
    b.add_spring(light, g[2, 1], 40.0, 0.05)
    if every:
        b.add_angle_springs([g[1, 0], g[2, 0], p[0]], [g[1, 1], g[2, 1], p[1]], [g[1, 2], g[2, 2], z[0]], 0.02, 0.001)
    if push is not None or not every:
        b.add_force(push if push is not None else Push())
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.01))
    b.add_force(pd.Wind((1.0, 0.0, 0.5), 0.005))
    b.add_force(pd.Attractor((0.1, 0.5, 0.2), 0.002, 0.1))
    b.add_force(pd.Vortex((0.1, 0.0, 0.1), (0.0, 1.0, 0.0), 0.003, 0.1))
    for field in FIELDS:
        b.add_force(field)
    if every:
        b.add_force(pd.MouseSpring(5.0, 0.05))
    system = b.build(device=device, precision=precision)
    if every:
        mouse(system).grab(MOUSE_PARTICLE, MOUSE_TARGET)
        system.mark_changed()
    return system


def mouse(system) -> pd.MouseSpring:
    return next(f for f in system.forces if isinstance(f, pd.MouseSpring))


def prepare(system, name):
    """Euler and midpoint are unstable at every useful dt on the scene's undamped zero-rest spring
    (their pre-flight limit is microseconds): 30 steps of 2 ms stay bounded, so let them run."""
    if name in ("euler", "midpoint"):
        system.check_stability = False
    return system


# --- comparisons ----------------------------------------------------------------------------------


def state(system) -> np.ndarray:
    return system.get_state().numpy()


def assert_same(fast, ref, what=""):
    """Bit-equal states, and the same time and step count."""
    a, b = state(ref), state(fast)
    if a.tobytes() != b.tobytes():
        k = int(np.argmax(a != b))
        raise AssertionError(f"{what}: states differ in {int(np.sum(a != b))} of {a.size} components, first at "
                             f"{k}: reference {a[k]!r}, fast path {b[k]!r} (max |diff| {np.abs(a - b).max():.3g})")
    assert_clock(fast, ref, what)


def assert_close(fast, ref, what="", ulps=ULPS):
    """States equal to rounding: max |fast - ref| <= ulps * eps * max(1, max |ref|); same clock."""
    assert_states_close(state(fast), state(ref), what, ulps)
    assert_clock(fast, ref, what)


def assert_states_close(fast, ref, what="", ulps=ULPS):
    """max |fast - ref| <= ulps * eps * max(1, max |ref|) (state arrays), fast finite."""
    assert np.all(np.isfinite(fast)), what
    bound = ulps * np.finfo(ref.dtype).eps * max(1.0, float(np.abs(ref).max()))
    err = float(np.abs(ref - fast).max())
    assert err <= bound, f"{what}: max |fast - reference| = {err:.3g} > {ulps} eps * scale = {bound:.3g}"


def assert_clock(fast, ref, what=""):
    # time is a float64 sum of dt in both paths (host and device clock): bit-equal
    assert fast.time == ref.time, (what, fast.time, ref.time)
    assert fast.step_count == ref.step_count, (what, fast.step_count, ref.step_count)


def assert_equivalent(fast, ref, exact, what=""):
    (assert_same if exact else assert_close)(fast, ref, what)


def reference(system, solver, dt, steps):
    for _ in range(steps):
        solver.step(system, dt)


def assert_nailed_still(system, start: np.ndarray):
    """Nailed particles: positions bit-identical to ``start``, velocities exactly 0."""
    n = system.particle_count
    nailed = system.nailed
    y = state(system).reshape(2, n, 3)
    x0 = start.reshape(2, n, 3)[0]
    assert y[0][nailed].tobytes() == x0[nailed].tobytes()
    assert np.all(y[1][nailed] == 0.0)


# --- the scenes are what they claim ----------------------------------------------------------------


def test_the_every_force_scene_has_every_force_and_fuses_with_every_fused_solver():
    system = cloth_scene(every=True)
    system.check_stability = False  # composition only here (Euler's limit is microseconds)
    kinds = {type(f) for f in system.forces}
    every = {getattr(pd, name) for name in pd.__all__
             if isinstance(getattr(pd, name), type) and issubclass(getattr(pd, name), pd.Force)} - {pd.Force}
    assert every <= kinds, f"add {sorted(c.__name__ for c in every - kinds)} to cloth_scene(every=True)"
    springs = next(f for f in system.forces if isinstance(f, pd.Springs))
    assert (springs.rest_length == 0.0).sum() == 2
    x = system.positions()
    assert np.any(np.all(x[springs.ends[:, 0]] == x[springs.ends[:, 1]], axis=1))  # coincident ends
    with_push = cloth_scene()
    with_push.check_stability = False
    for name in FUSED:
        stepper = system.stepper(make_solver(name), DT)
        assert stepper.fused and stepper.capturable, (name, stepper.reason)
        assert not stepper.comp.external
        stepper = with_push.stepper(make_solver(name), DT)
        assert stepper.fused and not stepper.capturable, (name, stepper.reason)
        assert [f.name for f in stepper.comp.external] == ["push"]  # the force with only `apply`
    for name in OTHERS:
        stepper = system.stepper(make_solver(name), DT)
        assert stepper.fused or stepper.reason, name


# --- every fused solver: bit-equal scene and every-force scene --------------------------------------


@pytest.mark.parametrize("name", FUSED)
def test_fast_path_is_bit_equal_to_the_reference(device, precision, name):
    # run split as 7 + 0 + 1 + 22 steps: where a run starts and ends must not matter
    ref, fast = (prepare(cloth_scene(device, precision), name) for _ in range(2))
    start = state(fast)
    reference(ref, make_solver(name), DT, STEPS)
    solver = make_solver(name)
    for steps in (7, 0, 1, STEPS - 8):
        fast.run(solver, DT, steps)
    assert fast.stepper(solver, DT).fused
    assert_equivalent(fast, ref, device == "cpu", f"{name} {precision} on {device}")
    assert_nailed_still(fast, start)
    assert np.abs(state(fast) - start).max() > 1e-3  # it moved


@pytest.mark.parametrize("name", ["midpoint", "rk4"])
def test_every_kind_of_fused_rk_stage_gives_the_reference_bits(name):
    # one stage kernel per kind of stage (RK4's position sum added up by its last stage): the
    # reference's sums, in its order, so its bits
    ref, fast = (prepare(cloth_scene("cpu", "float32"), name) for _ in range(2))
    reference(ref, make_solver(name), DT, 8)
    solver = make_solver(name)
    fast.run(solver, DT, 8)
    assert fast.stepper(solver, DT).fused
    assert_same(fast, ref, name)


def count_captures(monkeypatch) -> list:
    """Records every replay of a stepper's K-step graph from now on (Stepper._graph: the graph that
    ``run`` replays; a solver's own graphs inside a step, like implicit Euler's CG loop, are not counted)."""
    from particledyn.stepper import Stepper

    captures = []
    graph = Stepper._graph
    monkeypatch.setattr(Stepper, "_graph", lambda self, cur: (captures.append(cur), graph(self, cur))[1])
    return captures


@pytest.mark.parametrize("name", FUSED)
def test_every_force_scene_matches_the_reference_to_rounding(device, precision, name, monkeypatch):
    # The mouse is moved, let go and grabbed again between runs (as the sandbox does it, with
    # mark_changed). Two fast copies: `fast` replays graphs of 4 steps, `eager` runs each segment as
    # three runs shorter than a graph (0 steps included): graph replay against eager stepping, bits.
    segments = [(12, None), (8, ("move", (0.3, 1.1, 0.0))), (6, ("release",)), (5, ("grab", 13, (0.5, 0.7, 0.3)))]
    ref, fast, eager = (prepare(cloth_scene(device, precision, every=True), name) for _ in range(3))
    start = state(fast)
    solvers = [make_solver(name) for _ in range(3)]
    fast.stepper(solvers[1], DT).graph_steps = 4
    captures = count_captures(monkeypatch)
    for steps, edit in segments:
        for system in (ref, fast, eager):
            if edit is not None:
                m = mouse(system)
                {"move": m.move, "release": m.release, "grab": m.grab}[edit[0]](*edit[1:])
                system.mark_changed()
        reference(ref, solvers[0], DT, steps)
        n = len(captures)
        fast.run(solvers[1], DT, steps)
        assert len(captures) > n
        n = len(captures)
        for part in (steps // 2, 0, steps - steps // 2):
            eager.run(solvers[2], DT, part)
        assert len(captures) == n
    assert fast.stepper(solvers[1], DT).fused
    assert_same(eager, fast, "graph replay against eager stepping")
    if wp.get_device(device).is_cpu:  # the scatter terms run in the force order: the reference's sums
        assert_same(fast, ref, f"{name} {precision} on {device}")
    else:
        assert_close(fast, ref, f"{name} {precision} on {device}")
    assert_nailed_still(fast, start)


@pytest.mark.parametrize("name", other_solvers())
def test_other_solvers_through_run_equal_their_step_loop(device, precision, name):
    ref, fast = cloth_scene(device, precision), cloth_scene(device, precision)
    reference(ref, make_solver(name), DT, 5)
    solver = make_solver(name)
    fast.run(solver, DT, 2)
    fast.run(solver, DT, 3)
    stepper = fast.stepper(solver, DT)
    # falling back to `step` is the same loop (bits); a fused version must agree to rounding
    assert_equivalent(fast, ref, not stepper.fused, f"{name} (fused: {stepper.fused})")


def test_a_scene_without_forces_runs_fused():
    # the generated force struct of an empty force set has a placeholder field only
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]], [[1.0, -2.0, 0.5], [0.0, 0.0, 0.0]], [1.0, 2.0])
    b.nail(1)
    ref, fast = b.build(), b.build()
    reference(ref, pd.SymplecticEuler(), DT, 10)
    solver = pd.SymplecticEuler()
    fast.run(solver, DT, 10)
    assert fast.stepper(solver, DT).fused
    assert_same(fast, ref, "no forces")


# --- colliders --------------------------------------------------------------------------------------


def planes_scene(device="cpu", precision="float32"):
    """Particles bouncing off a floor (friction 0.3) and a tilted wall, two of them on a spring, one
    sliding on the floor until friction stops it."""
    b = pd.Builder()
    b.add_particles([[0.0, 0.05, 0.0], [0.1, 0.02, 0.0], [-0.1, 0.2, 0.05], [0.1, 0.0, 0.3]],
                    [[0.5, -1.0, 0.0], [0.0, -2.0, 0.3], [-2.0, 0.0, 0.0], [0.3, 0.0, 0.0]], [0.05, 0.05, 0.1, 0.05])
    b.add_spring(0, 1, 100.0, 0.1)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.001))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.6, friction=0.3)
    b.add_plane((-0.2, 0.0, 0.0), (1.0, 0.3, 0.0), restitution=0.8, friction=0.0)
    return b.build(device=device, precision=precision)


class OpaquePlanes(pd.Planes):
    """Planes that hide their fused terms: a collider the fast path cannot compose."""

    def fused_terms(self, system):
        return None


def test_planes_are_on_the_fast_path_and_a_collider_without_terms_falls_back_with_a_reason():
    system = planes_scene()
    stepper = system.stepper(pd.SymplecticEuler(), DT)
    if pd.Planes.fused_terms is pd.Collider.fused_terms:  # no terms of its own
        assert not stepper.fused and "fused terms" in stepper.reason, stepper.reason
    else:
        assert stepper.fused, stepper.reason

    def opaque():
        b = pd.Builder()
        b.add_particles([[0.0, 0.05, 0.0], [0.1, 0.02, 0.0]], [[0.5, -1.0, 0.0], [0.0, -2.0, 0.3]], 0.05)
        b.add_spring(0, 1, 100.0, 0.1)
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        floor = OpaquePlanes()
        floor.add((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.6, 0.3)
        b.add_collider(floor)
        return b.build()

    ref, fast = opaque(), opaque()
    solver = pd.SymplecticEuler()
    stepper = fast.stepper(solver, DT)
    assert not stepper.fused and "Planes(plane_count=1) has no fused terms" in stepper.reason, stepper.reason
    reference(ref, pd.SymplecticEuler(), DT, 40)
    fast.run(solver, DT, 40)
    assert_same(fast, ref, "a collider without fused terms: run is the step loop")
    assert ref.velocities()[1, 1] > 0.0  # it bounced


@pytest.mark.parametrize("name", FUSED)
def test_planes_match_the_reference(device, precision, name):
    ref, fast = planes_scene(device, precision), planes_scene(device, precision)
    solver = make_solver(name)
    for system in (ref, fast):
        system.check_stability = name not in ("euler", "midpoint")
    stepper = fast.stepper(solver, DT)
    if not stepper.fused:
        pytest.skip(f"planes are not on the fast path yet ({stepper.reason}): the reference runs either way")
    reference(ref, make_solver(name), DT, 60)
    fast.run(solver, DT, 25)
    fast.run(solver, DT, 35)
    assert_equivalent(fast, ref, device == "cpu", f"planes, {name} {precision} on {device}")
    v = ref.velocities()
    assert v[0, 1] > 0.0 and v[1, 1] > 0.0 and v[2, 0] > 0.0  # bounced off the floor (0, 1) and the wall (2)
    assert 0.0 <= v[3, 0] < 0.1  # friction slowed (or stopped) the sliding one
    x = fast.positions()
    assert np.all(x[:, 1] >= -1e-6) and np.all((x - [-0.2, 0.0, 0.0]) @ [1.0, 0.3, 0.0] >= -1e-6)  # no one behind a wall


@pytest.mark.parametrize("name", FUSED)
def test_eval_count_after_run_equals_the_reference(name):
    ref, fast = prepare(cloth_scene(), name), prepare(cloth_scene(), name)
    rs, fs = make_solver(name), make_solver(name)
    for system, advance in ((ref, lambda k: reference(ref, rs, DT, k)), (fast, lambda k: fast.run(fs, DT, k))):
        advance(6)
        system.set_state(state(system))
        advance(4)
    assert fast.eval_count == ref.eval_count


# --- the fused derivative (system.derivative) against deriv_eval ----------------------------------


@pytest.mark.parametrize("scene", ["cloth", "every", "planes"])
def test_fused_derivative_matches_deriv_eval(device, precision, scene):
    # at a state and time that are not the system's (twice: the recorded launches take the new t), and
    # at the system's own; planes: particle 3 rests on the floor, pushed into it (the contact force)
    make = {"cloth": cloth_scene, "every": lambda d, p: cloth_scene(d, p, every=True), "planes": planes_scene}[scene]
    system = make(device, precision)
    n = system.particle_count
    rng = np.random.default_rng(3)
    y0 = state(system).reshape(-1, 3)
    exact = device == "cpu" and scene != "every"
    for k, t in enumerate((0.37, 1.9)):
        y = y0 if scene == "planes" else y0 + 0.02 * rng.standard_normal(y0.shape)
        y = wp.array(y.reshape(-1), dtype=system.precision.scalar, device=device)
        ref = wp.empty_like(y)
        fast = wp.empty_like(y)
        count = system.eval_count
        system.deriv_eval(y, t, out=ref)
        system.derivative(y, t, out=fast)
        assert system.eval_count == count + 2
        a, b = ref.numpy(), fast.numpy()
        if exact:
            assert a.tobytes() == b.tobytes(), (scene, t, float(np.abs(a - b).max()))
        else:
            np.testing.assert_allclose(b, a, rtol=0, atol=ULPS * np.finfo(a.dtype).eps * np.abs(a).max())
        free = ~system.nailed
        assert np.all(b.reshape(2, n, 3)[:, ~free] == 0.0)  # nailed: exactly zero derivative
    if scene == "planes":
        f = a.reshape(2, n, 3)[1, 3]
        assert abs(f[1]) < 1e-6  # resting on the floor: the contact force cancels gravity there
    own_ref = system.deriv_eval().numpy().copy()
    own = system.derivative().numpy()
    (np.testing.assert_array_equal if exact else
     lambda u, w: np.testing.assert_allclose(u, w, rtol=0, atol=ULPS * np.finfo(w.dtype).eps * np.abs(w).max()))(
        own, own_ref)


def test_fused_derivative_after_unnailing_matches_deriv_eval(device):
    # on the CPU the scatter pass adds the springs' forces for nailed particles too: a nailed
    # particle's sum must not carry over into its first derivative once unnailed
    system = cloth_scene(device)
    y = state(system).reshape(-1, 3)
    system.set_state(y + 0.01 * np.random.default_rng(5).standard_normal(y.shape))  # springs at 0 and 2 stretched
    for _ in range(3):
        system.derivative()
    system.unnail([0, 2])
    ref = system.deriv_eval().numpy().copy()
    fast = system.derivative().numpy()
    np.testing.assert_allclose(fast, ref, rtol=0, atol=ULPS * np.finfo(ref.dtype).eps * np.abs(ref).max())


def test_new_field_objects_of_one_function_share_generated_code():
    def key(field):
        b = pd.Builder()
        b.add_particles([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], None, 1.0)
        b.add_force(pd.Gravity())
        b.add_force(field)
        return b.build().composition().key

    assert key(pd.Field(gust)) == key(pd.Field(gust))
    later = pd.Field(gust)
    assert key(later) == key(later)


# user fields with the same name and signature (one redefined): each system gets its own function
@wp.func
def bump(x: Any, v: Any, t: Any):
    return type(x)(type(t)(1.0), type(t)(0.0), type(t)(0.0))


bump_x = bump


@wp.func
def bump(x: Any, v: Any, t: Any):  # noqa: F811 (redefined on purpose)
    return type(x)(type(t)(0.0), type(t)(0.0), type(t)(5.0))


bump_z = bump


def test_user_fields_with_the_same_name_keep_their_own_bodies():
    def build(*fns):
        b = pd.Builder()
        b.add_particles([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], None, [1.0, 2.0])
        for fn in fns:
            b.add_force(pd.Field(fn))
        return b.build()

    for fns, vx, vz in (((bump_x,), 0.3, 0.0), ((bump_z,), 0.0, 1.5), ((bump_x, bump_z), 0.3, 1.5)):
        ref, fast = build(*fns), build(*fns)
        reference(ref, pd.SymplecticEuler(), 0.1, 3)
        fast.run(pd.SymplecticEuler(), 0.1, 3)
        assert_same(fast, ref, str([f.key for f in fns]))
        np.testing.assert_allclose(fast.velocities()[0], [vx, 0.0, vz], rtol=1e-6)  # a = f/m, 3 steps of 0.1 s


# --- edits between runs: the stepper notices them ----------------------------------------------------


@pytest.mark.parametrize("name", FUSED)
def test_mixing_step_and_run_equals_the_reference(name):
    # Verlet: the end-of-step acceleration a(x, v_pred) starts the next step in both paths, whichever ran it
    ref, fast = prepare(cloth_scene(), name), prepare(cloth_scene(), name)
    reference(ref, make_solver(name), DT, 10)
    solver = make_solver(name)
    fast.run(solver, DT, 3)
    reference(fast, solver, DT, 2)
    fast.run(solver, DT, 4)
    reference(fast, solver, DT, 1)
    assert_same(fast, ref, name)


@pytest.mark.parametrize("name", FUSED)
def test_changing_dt_between_runs_equals_the_reference(name):
    # Verlet: a new dt (a new stepper) still reuses the last step's acceleration, as the step loop does
    # six runs at five step sizes: more steppers than the system keeps (4), so one is evicted and rebuilt
    ref, fast = prepare(cloth_scene(), name), prepare(cloth_scene(), name)
    rs, fs = make_solver(name), make_solver(name)
    for k, h in enumerate([DT, DT / 2, DT / 3, DT / 4, DT / 5, DT]):
        reference(ref, rs, h, 2 + k % 2)
        fast.run(fs, h, 2 + k % 2)
    assert_same(fast, ref, name)


@pytest.mark.parametrize("name", FUSED)
def test_set_state_nail_and_unnail_between_runs_equal_the_reference(name):
    ref, fast = prepare(cloth_scene(), name), prepare(cloth_scene(), name)
    rng = np.random.default_rng(7)
    other = state(cloth_scene()).reshape(-1, 3) + 0.01 * rng.standard_normal((2 * ref.particle_count, 3))
    rs, fs = make_solver(name), make_solver(name)
    for system, advance in ((ref, lambda k: reference(ref, rs, DT, k)), (fast, lambda k: fast.run(fs, DT, k))):
        advance(4)
        system.set_state(other)
        advance(4)
        system.nail([4, 9])
        advance(3)
        system.unnail([0, 4])
        advance(3)
    assert_same(fast, ref, name)


@pytest.mark.parametrize("name", FUSED)
def test_setting_the_time_between_runs_equals_the_reference(name):
    # the device clock follows system.time set from outside (time-dependent forces see it)
    ref, fast = prepare(cloth_scene(), name), prepare(cloth_scene(), name)
    rs, fs = make_solver(name), make_solver(name)
    for system, advance in ((ref, lambda k: reference(ref, rs, DT, k)), (fast, lambda k: fast.run(fs, DT, k))):
        advance(5)
        system.time = 0.0
        advance(5)
    assert_same(fast, ref, name)


# --- determinism and CUDA graphs ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["symplectic-euler", "verlet", "rk4", "implicit-euler"])
def test_graph_replay_equals_eager_stepping(device, precision, name, monkeypatch):
    # the default graph_steps (CUDA graphs on a GPU, Warp's graphs on the CPU); the mouse moves between
    # runs (an array write that the captured graphs read)
    graphed, eager, ref = (cloth_scene(device, precision, every=True) for _ in range(3))
    sg, se, sr = make_solver(name), make_solver(name), make_solver(name)
    k = graphed.stepper(sg, DT).graph_steps
    assert k >= 2 and graphed.stepper(sg, DT).capturable
    captures = count_captures(monkeypatch)
    # k + 1, k + 1, k steps: both start buffers get a graph, one is replayed
    for steps, target in ((k + 1, None), (k + 1, (0.3, 1.0, 0.0)), (k, (0.1, 0.8, 0.2))):
        for system in (graphed, eager, ref):
            if target is not None:
                mouse(system).move(target)
        n = len(captures)
        graphed.run(sg, DT, steps)
        assert len(captures) > n
        n = len(captures)
        for part in (k - 1, steps - (k - 1)):
            eager.run(se, DT, part)
        assert len(captures) == n  # no graph for runs shorter than graph_steps
        reference(ref, sr, DT, steps)
    assert_same(graphed, eager, f"graph replay against eager, {name} {precision}")
    assert_close(graphed, ref, f"graph replay against the reference, {name} {precision}")


@pytest.mark.parametrize("name", ["verlet", "implicit-euler"])
@pytest.mark.parametrize("layout", ["scatter", "csr", "ell", "ell-rest"])
def test_every_spring_layout_gives_the_reference_bits(layout, name, precision, monkeypatch):
    # the CPU can run each of the springs' fast-path terms (the GPU's gathers included), forces and
    # Jacobian products alike: all of them sum a particle's springs in spring order (the ELL walks'
    # empty slots skipped), so each gives the reference's bits
    monkeypatch.setitem(pd.Springs.layouts, "cpu", layout)
    ref, fast = prepare(cloth_scene("cpu", precision), name), prepare(cloth_scene("cpu", precision), name)
    reference(ref, make_solver(name), DT, 8)
    solver = make_solver(name)
    fast.run(solver, DT, 8)
    assert fast.stepper(solver, DT).fused
    assert_same(fast, ref, f"{layout} layout, {name}")
    np.testing.assert_array_equal(fast.derivative().numpy(), fast.deriv_eval().numpy())


def mesh_cloth(precision="float32"):
    """A 7 x 7 vertex cloth from a jittered quad mesh (every rest length its own): more parameter classes
    than a packed ELL slot holds (127), two (ks, kd) pairs; two corners nailed, gravity, drag."""
    rng = np.random.default_rng(3)
    u, w = np.meshgrid(np.arange(7), np.arange(7), indexing="ij")
    vertices = np.stack([0.1 * u, np.zeros_like(u, dtype=float), 0.1 * w], axis=-1).reshape(-1, 3)
    vertices = vertices + 0.01 * rng.standard_normal(vertices.shape)
    q = (np.arange(6)[:, None] * 7 + np.arange(6)[None, :]).reshape(-1)
    faces = np.stack([q, q + 7, q + 8, q + 1], axis=1)
    b = pd.Builder()
    g = b.add_cloth_mesh(vertices + [0.0, 1.0, 0.0], faces, density=5.0, stiffness=300.0, damping=0.05,
                         bend_stiffness=20.0)
    b.nail([g[0], g[6]])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(pd.Drag(0.01))
    return b.build(device="cpu", precision=precision)


@pytest.mark.parametrize("name", ["symplectic-euler", "implicit-euler"])
@pytest.mark.parametrize("layout", ["csr", "ell", "ell-rest"])
def test_a_mesh_cloth_with_many_classes_walks_ell_with_rest_lengths_and_gives_the_reference_bits(
        layout, name, precision, monkeypatch):
    # a cloth of one parameter class per rest length: "ell" takes the rest lengths per slot (the class
    # then indexes (ks, kd) alone), whose forces and Jacobian walks sum in the CSR walk's (spring)
    # order: the reference's bits, and the CSR walk's
    monkeypatch.setitem(pd.Springs.layouts, "cpu", layout)
    ref, fast = mesh_cloth(precision), mesh_cloth(precision)
    springs = next(f for f in fast.forces if isinstance(f, pd.Springs))
    assert springs.class_count > 127
    assert springs.walk(fast) == ("csr" if layout == "csr" else "ell-rest")
    reference(ref, make_solver(name), DT, 8)
    solver = make_solver(name)
    fast.run(solver, DT, 8)
    assert fast.stepper(solver, DT).fused
    assert_same(fast, ref, f"{layout} layout, {name}")
    np.testing.assert_array_equal(fast.derivative().numpy(), fast.deriv_eval().numpy())


@pytest.mark.parametrize("coincident_at", [3, 21, None], ids=["in-a-group", "in-the-last-group", "none"])
def test_grouped_spring_scatter_gives_the_reference_bits(precision, coincident_at):
    # on the CPU, springs without a zero rest length are scattered a group at a time (their forces side
    # by side, then added in spring order); a group holding a spring whose ends coincide (the fallback
    # direction) and the last, partial group go one spring at a time: every case the reference's bits
    from particledyn.kernels.forces import spring_walks as spring_kernels

    rng = np.random.default_rng(5)
    n, m = 12, 2 * spring_kernels.SCATTER_GROUP + 7       # two whole groups and a partial one
    x = rng.uniform(-0.5, 0.5, (n, 3))
    first = np.where(np.arange(m) % 3 == 2, rng.integers(0, n, m), 0)   # most springs at particle 0: the order counts
    ends = np.stack([first, (first + rng.integers(1, n, m)) % n], axis=1)
    if coincident_at is not None:
        x[ends[coincident_at, 1]] = x[ends[coincident_at, 0]]

    def scene():
        b = pd.Builder()
        b.add_particles(x, rng_v, np.full(n, 0.1))
        b.add_springs(ends[:, 0], ends[:, 1], rng_k, 0.05, rng_r)
        b.add_force(pd.Gravity())
        return b.build(device="cpu", precision=precision)

    rng_v, rng_k, rng_r = rng.normal(0.0, 0.3, (n, 3)), rng.uniform(5.0, 20.0, m), rng.uniform(0.1, 0.6, m)
    ref, fast = scene(), scene()
    if coincident_at is not None:
        assert np.any(np.all(ref.positions()[ends[:, 0]] == ref.positions()[ends[:, 1]], axis=1))
    reference(ref, pd.SymplecticEuler(), 1e-3, 5)
    solver = pd.SymplecticEuler()
    fast.run(solver, 1e-3, 5)
    springs = next(f for f in fast.forces if isinstance(f, pd.Springs))
    term, = springs.fused_terms(fast)
    assert term.func is spring_kernels.spring_scatter_group and term.count == 3
    assert_same(fast, ref, f"grouped scatter, coincident spring {coincident_at}")
    np.testing.assert_array_equal(fast.derivative().numpy(), fast.deriv_eval().numpy())
