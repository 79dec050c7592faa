"""Built-in scenes: the registry, resolution-independent parameters, refinement, and the solver choice."""

import inspect
import math

import numpy as np
import pytest

import particledyn as pd
from particledyn.scenes import (FRAME_DT, IMPLICIT_OMEGA_DT, MAX_EVALUATIONS, SCENES, Scene, available_scenes,
                                check_solver, choose, default_dt, get_scene, runnable_solvers)
from particledyn.scenes.cloth import hanging_cloth
from particledyn.scenes.network import knn_pairs, spring_network
from particledyn.scenes.rope import rope
from particledyn.solvers import SOLVERS

# small sizes for the every-solver run (the smallest that still have every kind of spring)
SMALL = {"hanging-cloth": 6, "cloth-drop": 6, "rope": 8, "bouncing-balls": 8, "stiff-cloth": 6, "spring-network": 60,
         "drape": 6, "napkin": 1}
# the every-solver matrix leaves out the shape scenes (their fused kernels, compiled per solver and precision,
# cost minutes on the CI machine; tests/test_shapes.py and tests/test_drape.py run them)
EVERY_SOLVER = [name for name in SMALL if name not in ("drape", "napkin")]


def sample(system, solver, dt, duration, every=0.05, what=lambda x: x.mean(axis=0)):
    """``what(positions)`` every ``every`` seconds of simulated time [s] up to ``duration``, stacked."""
    per = max(1, math.ceil(every / dt))
    out = []
    for _ in range(round(duration / every)):
        system.run(solver, every / per, per)
        out.append(what(system.positions()))
    return np.array(out)


# --- the registry ------------------------------------------------------------------------------------


def test_registry_holds_scenes_with_builder_functions():
    assert set(SCENES) == set(SMALL) and available_scenes() == SCENES
    for name, scene in SCENES.items():
        assert isinstance(scene, Scene) and scene.name == name and scene.sized
        assert inspect.isfunction(scene.build) and scene.build.__module__.startswith("particledyn.scenes.")
        assert scene.build.__doc__.strip().splitlines()[0].endswith(".")
        assert scene.min_size <= SMALL[name] <= scene.size


def test_scene_names_are_case_insensitive_and_typos_get_a_suggestion():
    cloth = SCENES["hanging-cloth"]
    for spelling in ("hanging-cloth", "Hanging-Cloth", " HANGING_CLOTH "):
        assert get_scene(spelling) is cloth
    with pytest.raises(pd.SceneError, match=r"unknown scene 'hangin-clth' \(did you mean 'hanging-cloth'\?"):
        get_scene("hangin-clth")
    with pytest.raises(pd.SceneError) as info:
        get_scene("teapot")
    assert "did you mean" not in str(info.value) and all(name in str(info.value) for name in SCENES)


@pytest.mark.parametrize("name", list(SMALL))
def test_sizes_below_the_minimum_or_fractional_are_refused(name):
    scene = SCENES[name]
    with pytest.raises(pd.SceneError, match=rf"scene '{name}': size must be >= {scene.min_size} .*got {scene.min_size - 1}"):
        scene.builder(scene.min_size - 1)
    with pytest.raises(pd.SceneError, match="size must be an integer"):
        scene.builder(scene.min_size + 0.5)
    assert scene.builder(scene.min_size).build().particle_count >= 1
    with pytest.raises(pd.SceneError, match=f"{scene.build.__name__}: size must be >= {scene.min_size}"):
        scene.build(scene.min_size - 1, 0)  # the builder function itself refuses too (no silent clamp)


def test_bad_physical_parameters_name_the_parameter():
    for call, words in [(lambda: hanging_cloth(8, total_mass=-1.0), "hanging_cloth: total_mass must be finite and > 0"),
                        (lambda: hanging_cloth(8, damping_ratio=math.nan), "hanging_cloth: damping_ratio"),
                        (lambda: rope(8, drag=-0.1), "rope: drag must be finite and >= 0"),
                        (lambda: spring_network(50, youngs_modulus=0.0), "spring_network: youngs_modulus")]:
        with pytest.raises(pd.SceneError, match=words):
            call()


# --- resolution-independent parameters (closed forms) ---------------------------------------------------


@pytest.mark.parametrize("size", [8, 24])
def test_cloth_springs_masses_and_drag_follow_the_physical_parameters(size):
    width, mass, Y, zeta, rate = 1.0, 0.25, 200.0, 0.001, 0.2
    system = hanging_cloth(size).build(precision="float64")
    springs, drag = system.forces[0], system.forces[2]
    h = width / (size - 1)
    assert system.masses.sum() == pytest.approx(mass) and np.ptp(system.masses) == 0
    structural = np.isclose(springs.rest_length, h) | np.isclose(springs.rest_length, h * math.sqrt(2))
    bend = np.isclose(springs.rest_length, 2 * h)
    assert (structural | bend).all() and bend.sum() == 2 * size * (size - 2)
    np.testing.assert_allclose(springs.stiffness[structural], Y)
    np.testing.assert_allclose(springs.stiffness[bend], 0.1 * Y)
    tau = 2 * zeta / math.sqrt(Y / mass)  # Kelvin-Voigt relaxation time of the whole cloth's stretch mode
    np.testing.assert_allclose(springs.damping, tau * springs.stiffness, rtol=1e-12)
    assert drag.k / system.masses[0] == pytest.approx(rate)


@pytest.mark.parametrize("size", [9, 33])
def test_cloth_stretch_energy_density_is_that_of_one_membrane(size):
    # A uniform strain eps along x stores (1/2) eps^2 C11 per unit area: counting springs by hand,
    # structural x springs (n (n-1) of them, stretched eps h), shear springs (2 (n-1)^2, eps h / sqrt 2)
    # and x bend springs (n (n-2), 2 eps h, ks = Y / 10) give C11 = Y (n / (n-1) + 1 + 0.4 n (n-2) / (n-1)^2),
    # which tends to 2.4 Y whatever the resolution.
    Y, eps, n = 200.0, 1e-5, size
    system = hanging_cloth(n).build(precision="float64")
    springs = system.forces[0]
    x = system.positions()
    x[:, 0] *= 1.0 + eps
    length = np.linalg.norm(x[springs.ends[:, 0]] - x[springs.ends[:, 1]], axis=1)
    density = np.sum(0.5 * springs.stiffness * (length - springs.rest_length) ** 2) / 1.0**2
    c11 = Y * (n / (n - 1) + 1 + 0.4 * n * (n - 2) / (n - 1) ** 2)
    assert density == pytest.approx(0.5 * eps**2 * c11, rel=1e-3)
    assert density == pytest.approx(0.5 * eps**2 * 2.4 * Y, rel=3.0 / n)


@pytest.mark.parametrize("size", [10, 40])
def test_rope_constants_give_a_rod_of_fixed_EA_and_EI(size):
    length, mass, EA, EI, zeta, rate = 1.0, 0.1, 40.0, 2.0e-5, 0.001, 0.2
    system = rope(size).build(precision="float64")
    names = [f.name for f in system.forces]
    springs, angles, drag = (system.forces[names.index(k)] for k in ("springs", "angle_springs", "drag"))
    s = length / (size - 1)
    assert system.masses.sum() == pytest.approx(mass)
    np.testing.assert_allclose(springs.stiffness * s, EA)
    np.testing.assert_allclose(angles.k * s, EI)
    tau = 2 * zeta * math.sqrt(mass * length / EA)
    np.testing.assert_allclose(springs.damping, tau * springs.stiffness)
    np.testing.assert_allclose(angles.kd, tau * angles.k)
    assert drag.k / system.masses[0] == pytest.approx(rate)


# --- refinement: a larger size is a finer model of the same object ------------------------------------------


def _explicit_run(system, duration, what):
    solver = pd.Verlet()
    return sample(system, solver, min(1e-3, 0.8 * system.max_stable_dt(solver)), duration, what=what)


def test_hanging_cloth_16_and_64_swing_the_same_within_the_discretization():
    # float64, Verlet below its stable step, 0.5 s: the centre of mass and the two free corners.
    # Measured: 16 vs 64 differ by 1.3 cm (centre) and 3.1 cm (corners) out of a 0.52 m drop;
    # 8 vs 64 by 2.2 and 8.9 cm. (Before drag and damping followed the particle mass, 64 crept
    # down 5 cm while 16 swung down 38 cm.)
    def what(x):
        free_corners = x[[-math.isqrt(len(x)), -1]]  # the two ends of the last row (rows run along +z)
        return np.concatenate([x.mean(axis=0), free_corners.mean(axis=0)])

    runs = {n: _explicit_run(hanging_cloth(n).build(precision="float64"), 0.5, what) for n in (8, 16, 64)}
    com = {n: r[:, :3] for n, r in runs.items()}
    corner = {n: r[:, 3:] for n, r in runs.items()}
    drop = com[64][0, 1] - com[64][-1, 1]
    assert drop > 0.4  # it swings down (free fall would be 1.2 m), it does not creep
    dev = lambda a, b, n, m: np.abs(a[n] - a[m]).max()  # noqa: E731
    assert dev(com, com, 16, 64) < 0.02 and dev(corner, corner, 16, 64) < 0.05
    assert dev(com, com, 16, 64) < 0.7 * dev(com, com, 8, 64)             # convergence: finer agrees better
    assert dev(corner, corner, 16, 64) < 0.5 * dev(corner, corner, 8, 64)


def test_rope_refines_to_the_same_motion():
    # Measured: 24 vs 96 differ by 8 mm (centre) and 3.9 cm (free end); 12 vs 96 by 2.0 and 8.9 cm.
    runs = {n: _explicit_run(rope(n).build(precision="float64"), 0.5, lambda x: np.concatenate([x.mean(0), x[-1]]))
            for n in (12, 24, 96)}
    dev = lambda n, m, part: np.abs(runs[n][:, part] - runs[m][:, part]).max()  # noqa: E731
    com, tip = slice(0, 3), slice(3, 6)
    assert dev(24, 96, com) < 0.012 and dev(24, 96, tip) < 0.05
    assert dev(24, 96, com) < 0.6 * dev(12, 96, com) and dev(24, 96, tip) < 0.6 * dev(12, 96, tip)


def test_spring_network_sags_the_same_at_two_sizes():
    # A random network is not a lattice: two sizes are two samples of the same material (the affine
    # modulus estimate, E = sum ks l^2 / (6 V)). Measured: the centre's drop agrees within 1 mm.
    drops = []
    for n in (2000, 8000):
        system = spring_network(n, 0).build(precision="float64")
        y0 = system.positions()[:, 1].mean()
        drops.append(y0 - _explicit_run(system, 0.5, lambda x: x[:, 1].mean()))
    assert drops[1].max() > 0.05  # it sags
    assert np.abs(drops[0] - drops[1]).max() < 0.1 * drops[1].max()


def test_knn_pairs_leave_no_seam_in_the_network():
    # Uniform random points: as many springs cross any horizontal plane as any other (within noise).
    # With two Z-orders whose seams coincide at y = 1/2 (the old shift), 53 springs crossed it
    # against a median of 680, and a spring network torn there fell in half.
    x = np.random.default_rng(0).random((8000, 3))
    i, j = knn_pairs(x, 6)
    lo, hi = np.minimum(x[i, 1], x[j, 1]), np.maximum(x[i, 1], x[j, 1])
    crossing = np.array([np.sum((lo < y) & (hi > y)) for y in np.linspace(0.05, 0.95, 37)])
    assert crossing.min() > 0.75 * np.median(crossing)


# --- the solver and step a scene runs with --------------------------------------------------------------


@pytest.mark.parametrize("name", list(SMALL))
def test_choose_keeps_the_scene_defaults_at_the_default_size(name):
    scene = SCENES[name]
    system = scene.builder().build()
    choice = choose(scene, system)
    assert (choice.solver.name, choice.dt, choice.reason) == (scene.solver, scene.dt, None)
    assert choice.dt <= 0.8 * system.max_stable_dt(choice.solver) * (1 + 1e-12)  # the default dt is stable


def test_a_fine_cloth_defaults_to_implicit_euler_at_large_steps_and_says_why():
    scene = SCENES["hanging-cloth"]
    system = scene.builder(512).build()
    explicit = default_dt(scene, system, pd.Verlet())
    choice = choose(scene, system)
    assert isinstance(choice.solver, pd.ImplicitEuler)
    assert 100 * explicit < choice.dt <= FRAME_DT
    if choice.preconditioner == "jacobi":  # block Jacobi's CG converges up to this omega_max dt
        assert system.omega_max() * choice.dt <= IMPLICIT_OMEGA_DT * (1 + 1e-12)
    else:  # the multigrid's iterations hardly grow with it: one step per frame
        assert choice.preconditioner == "multigrid" and choice.dt == FRAME_DT
    assert "verlet is stable only below" in choice.reason and "implicit-euler" in choice.reason
    assert f"{round(scene.duration / choice.dt):,} steps" in choice.reason
    # at 64 per side Verlet's 15,000 steps are still less work than implicit Euler's CG iterations
    mid = choose(scene, scene.builder(64).build())
    assert mid.solver.name == "verlet" and "0.8 of verlet's estimated stable step" in mid.reason


def test_the_implicit_choice_runs_where_damping_limits_the_explicit_step():
    # A strongly damped cloth (zeta 0.05): the damping rate, not omega, limits Verlet, so implicit
    # Euler takes over already at 48 per side; two of its steps converge and stay finite.
    scene = Scene("damped-cloth", "test", lambda n, s: hanging_cloth(n, s, damping_ratio=0.05), size=8, min_size=2)
    system = scene.builder(48).build(precision="float64")
    choice = choose(scene, system)
    assert isinstance(choice.solver, pd.ImplicitEuler) and choice.dt == FRAME_DT
    x0 = system.positions()
    system.run(choice.solver, choice.dt, 2)
    x = system.positions()
    assert np.isfinite(x).all() and choice.solver.last_iterations < choice.solver.max_iter
    assert x[:, 1].mean() < x0[:, 1].mean()  # it falls


def test_a_named_solver_is_kept_at_a_stable_dt_and_a_given_dt_as_it_is():
    scene = SCENES["hanging-cloth"]
    system = scene.builder(64).build()
    rk4 = choose(scene, system, "rk4")
    assert isinstance(rk4.solver, pd.RK4) and rk4.dt == pytest.approx(0.8 * system.max_stable_dt(rk4.solver))
    assert rk4.reason.startswith(f"dt = {rk4.dt:.3g} s, not the scene's 0.0005 s")
    given = choose(scene, system, pd.SymplecticEuler(), dt=1e-5)
    assert isinstance(given.solver, pd.SymplecticEuler) and given.dt == 1e-5 and given.reason is None
    implicit = choose(scene, scene.builder().build(), "implicit-euler")  # named for a scene of small steps
    assert implicit.dt == FRAME_DT and "implicit-euler, one step per frame (120 steps for 2 s)" in implicit.reason
    tuned = choose(scene, system, "rk45", options={"rtol": 1e-3})
    assert tuned.solver.rtol == 1e-3 and tuned.dt == FRAME_DT  # adaptive: it stops once per frame
    drop = SCENES["cloth-drop"]
    assert choose(drop, drop.builder(8).build(), "rk45").dt == drop.dt  # ... unless colliders respond per stop
    with pytest.raises(pd.SceneError, match="unknown solver"):
        choose(scene, system, "leapfrog")


@pytest.mark.slow
def test_implicit_euler_is_capped_by_the_forces_it_treats_explicitly():
    # The rope's angle springs have no Jacobian: implicit Euler steps them explicitly. At 400
    # particles their stable step is below the scene's dt, and choose() says so.
    scene = SCENES["rope"]
    system = scene.builder(400).build(precision="float64")
    choice = choose(scene, system, "implicit-euler")
    assert choice.dt < scene.dt and "treats explicitly" in choice.reason

    def stretch(dt):  # largest segment length / rest length after 0.1 s
        rope_system = scene.builder(400).build(precision="float64")
        rope_system.run(pd.ImplicitEuler(), dt, round(0.1 / dt))
        return np.linalg.norm(np.diff(rope_system.positions(), axis=0), axis=1).max() * 399

    assert stretch(choice.dt) < 1.1
    # 4x over it (max_stable_dt says inf) the angle springs pump the rope apart: segments reach many
    # times their rest length, and no watchdog notices (the state stays finite and small)
    assert stretch(4 * choice.dt) > 2.0


@pytest.mark.parametrize("name", ["verlet", "symplectic-euler", "rk4"])
def test_the_stable_step_holds_where_stiffness_and_damping_bind_together(name):
    # A rope damped in proportion to its stiffness (Kelvin-Voigt, zeta ~ 0.47 in its stiffest mode):
    # max_stable_dt holds at 1.1x and fails by 2x. (Taking the two limits apart, omega h < 2 and
    # c h < 2, Verlet and symplectic Euler blew up at 0.8x of that estimate.)
    def run(dt):
        system = rope(48, damping_ratio=0.005).build(precision="float64")
        system.check_stability = False
        system.run(pd.make_solver(name), dt, 1500)
        return system

    est = rope(48, damping_ratio=0.005).build(precision="float64").max_stable_dt(pd.make_solver(name))
    assert np.isfinite(run(1.1 * est).positions()).all()
    with pytest.raises(pd.InstabilityError):
        run(2.0 * est)


def _undamped(name):
    """The scene ``name`` with undamped springs and no drag (the cloths, rope and network take both)."""
    scene = SCENES[name]
    return Scene(name, "undamped", lambda n, seed: scene.build(n, seed, damping_ratio=0.0, drag=0.0),
                 size=scene.size, min_size=scene.min_size)


@pytest.mark.parametrize("name", ["hanging-cloth", "rope", "spring-network", "stiff-cloth", "cloth-drop"])
def test_euler_and_midpoint_are_refused_on_undamped_springs_naming_the_solvers_that_can(name):
    scene = _undamped(name)
    system = scene.builder(SMALL[name]).build()
    assert system.max_stable_dt(pd.Euler()) == 0.0
    with pytest.raises(pd.SceneError) as info:
        check_solver(scene, system, pd.Euler())
    message = str(info.value)
    assert message.startswith(f"{name}: euler cannot run this scene at any dt") and "omega_max" in message
    assert message.split("solvers that can: ")[1].split(", ") == runnable_solvers(scene, system)
    for solver in ("euler", "midpoint"):  # midpoint's estimate is a rounding-level sliver above 0
        assert system.max_stable_dt(pd.make_solver(solver)) < scene.duration / MAX_EVALUATIONS["cpu"]
        with pytest.raises(pd.SceneError) as info:
            choose(scene, system, solver)
        can = str(info.value).split("solvers that can")[1].split(": ")[1].split(" (")[0].split(", ")
        assert {"verlet", "rk4", "implicit-euler"} <= set(can) and not {"euler", "midpoint"} & set(can)


def test_a_stable_step_too_small_to_finish_is_refused_naming_the_solvers_that_can():
    # Verlet on a 256 x 256 cloth: its stable step (the damping rate grows as size^2) would take
    # about 180,000 steps for the scene's 2 s, more than a CPU does in a minute.
    scene = SCENES["hanging-cloth"]
    system = scene.builder(256).build()
    verlet = pd.Verlet()
    assert scene.duration / (0.8 * system.max_stable_dt(verlet)) > MAX_EVALUATIONS["cpu"]
    with pytest.raises(pd.SceneError, match=r"hanging-cloth: verlet would take [\d,]+ steps of .* the limit on cpu is "
                                            r"100,000\); solvers that can do it in fewer: (\S+, )*implicit-euler"):
        choose(scene, system, "verlet")
    assert choose(scene, system, "verlet", steps=10).solver.name == "verlet"  # a fixed step count: no budget
    assert choose(scene, system, "verlet", duration=0.1).dt == pytest.approx(0.8 * system.max_stable_dt(verlet))
    able = runnable_solvers(scene, system)
    assert "verlet" not in able and "implicit-euler" in able
    assert isinstance(choose(scene, system).solver, pd.ImplicitEuler)  # the scene's own choice runs


def test_euler_on_undamped_springs_grows_at_any_step():
    # The reason for the refusal: explicit Euler multiplies an undamped oscillation's energy by
    # 1 + (omega dt)^2 per step, whatever dt. An undamped, weightless cloth stretched by 1 %:
    for dt in (1e-3, 1e-4, 1e-5):
        b = pd.Builder()
        grid = b.add_cloth_grid(5, 5, 0.25, mass=0.01, stiffness=200.0, damping=0.0)
        b.nail([grid[0, 0], grid[0, -1]])
        system = b.build(precision="float64")
        system.set_state(np.concatenate([system.positions() * [1.0, 1.0, 1.01], system.velocities()]))
        e0 = system.energy()
        try:
            system.run(pd.Euler(), dt, round(0.02 / dt))
        except pd.InstabilityError:
            continue  # grew until the watchdog stopped it
        assert system.energy() > e0 * (1.0 + 1e-3)
    balls = SCENES["bouncing-balls"]
    assert check_solver(balls, balls.builder(4).build(), pd.Euler()) == math.inf  # no springs: Euler is fine


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("solver_name", list(SOLVERS))
@pytest.mark.parametrize("name", EVERY_SOLVER)
def test_every_scene_runs_with_every_solver_or_is_refused_up_front(name, solver_name, precision):
    scene = SCENES[name]
    system = scene.builder(SMALL[name]).build(precision=precision)
    try:
        choice = choose(scene, system, solver_name)  # at the solver's defaults (adaptive tolerances: the precision's)
    except pd.SceneError as e:  # refused: no stable dt, or one that takes more evaluations than the budget
        solver = pd.make_solver(solver_name)
        limit = system.max_stable_dt(solver)
        assert limit == 0.0 or scene.duration / (0.8 * limit) * solver.evals_per_step > MAX_EVALUATIONS["cpu"]
        assert "solvers that can" in str(e)
        return
    v0 = system.velocities()
    system.run(choice.solver, choice.dt, 3)
    assert system.time == pytest.approx(3 * choice.dt)
    assert np.isfinite(system.positions()).all() and np.isfinite(system.velocities()).all()
    assert not np.array_equal(system.velocities(), v0)  # it moves (3 steps of 3e-5 s move no float32 position)
    if solver_name in ("rk45", "dop853"):
        # default tolerances that the precision resolves: the controller's steps are limited by the
        # method's stability (or the outer step), not shrunk chasing rounding noise (tolerances near
        # float32's eps took 2.4e-6 s steps on the hanging cloth, 1e-3 of this bound); measured >= 0.28
        bound = min(choice.dt, type(choice.solver)(adaptive=False).max_stable_dt(system))
        assert 3 * choice.dt / choice.solver.accepted_steps >= 0.1 * bound
