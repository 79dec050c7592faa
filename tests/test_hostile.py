"""Hostile arguments at every public entry point: wrong types and values (str, None, NaN, inf,
negative, huge, wrong shape, wrong dtype) raise ``pd.SceneError`` naming the argument, never an
AttributeError, a TypeError or a plain ValueError, and change nothing (no file, no state).

The classes of hostile input are the strategies below; Hypothesis draws from them (a small,
derandomized profile: the whole file runs in seconds)."""

import contextlib
import io
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import particledyn as pd
from particledyn.cli import main as cli_main
from particledyn.sandbox import Sandbox

settings.register_profile("hostile", max_examples=30, deadline=None, derandomize=True, database=None,
                          suppress_health_check=[HealthCheck.too_slow])
HOSTILE = settings.get_profile("hostile")

# --- the classes of hostile input ------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")
text = st.text(max_size=12)
not_finite = st.sampled_from([NAN, INF, -INF, np.float32("nan"), np.float64("inf")])
huge_ints = st.sampled_from([2**63, 2**70, -(2**70), 10**30])
objects = st.sampled_from([object(), [], {}, (), [1.0], {"x": 1}, 1 + 2j, b"1", bytearray(b"x")])
bools = st.booleans()
#: Not a number at all (strings, bytes, bools, containers, complex; None where None is no default).
not_a_number = st.one_of(text, st.none(), bools, objects)
not_a_number_but_none = st.one_of(text, bools, objects)
#: What no positive finite number is.
not_positive = st.one_of(not_a_number, not_finite, st.floats(max_value=0.0, allow_nan=False),
                         st.integers(max_value=0))
#: What no non-negative finite number is.
not_non_negative = st.one_of(not_a_number, not_finite, st.floats(max_value=-1e-9, allow_nan=False),
                             st.integers(max_value=-1))
#: What no count >= 1 is (floats, even whole ones, are refused: 2.0 is not a count).
not_a_count = st.one_of(not_a_number, not_finite, huge_ints, st.integers(max_value=0),
                        st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([np.float64(3.0), 2.5]))
#: What no 3-vector is: wrong shape, wrong dtype, non-finite entries.
not_a_vec3 = st.one_of(not_a_number, st.floats(allow_nan=False), st.lists(st.floats(-1, 1), max_size=6).filter(
    lambda v: len(v) != 3), st.sampled_from([[NAN, 0.0, 0.0], [0.0, INF, 0.0], ["1", "2", "3"], [True, 0, 0],
                                             np.zeros((3, 1)), np.zeros(3, dtype=complex), np.array(["a"] * 3),
                                             [[0, 0, 0]], [0, 0, 1e400]]))
#: Not a solver object (names included: pd.make_solver turns a name into one).
not_a_solver = st.one_of(not_a_number, st.sampled_from(["rk4", "verlet", pd.RK4, pd.Gravity((0, 0, 0))]))


def refused(call, *words):
    """Runs ``call``: it must raise SceneError whose message holds each of ``words``."""
    with pytest.raises(pd.SceneError) as e:
        call()
    message = str(e.value)
    for w in words:
        assert w in message, message
    return message


@pytest.fixture(scope="module")
def system():
    b = pd.Builder()
    grid = b.add_cloth_grid(3, 3, 0.1, mass=0.01, stiffness=10.0)
    b.nail(grid[0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b.build(precision="float64")


# --- solvers and the system ------------------------------------------------------------------------


@HOSTILE
@given(dt=st.one_of(not_positive, st.just("0.001")))
def test_a_hostile_time_step(system, dt):
    before = system.get_state().numpy().copy()
    refused(lambda: pd.SymplecticEuler().step(system, dt), "dt")
    refused(lambda: system.run(pd.SymplecticEuler(), dt, 1), "dt")
    np.testing.assert_array_equal(system.get_state().numpy(), before)


@HOSTILE
@given(steps=st.one_of(not_a_number, not_finite, huge_ints, st.integers(max_value=-1), st.just(2.5), st.just("3")))
def test_hostile_steps(system, steps):
    refused(lambda: system.run(pd.SymplecticEuler(), 1e-4, steps), "steps")


@HOSTILE
@given(solver=not_a_solver)
def test_a_hostile_solver(system, solver):
    refused(lambda: system.run(solver, 1e-4, 1), "solver")
    refused(lambda: system.max_stable_dt(solver), "solver")


@HOSTILE
@given(state=st.one_of(not_a_number, not_finite, st.lists(st.floats(-1, 1), max_size=20),
                       st.sampled_from(["abc", np.zeros((2, 2)), np.array(["1"] * 54), np.zeros(54, dtype=complex),
                                        np.full(54, NAN), np.full(54, 1e400), [[0.0] * 3] * 5])))
def test_a_hostile_state(system, state):
    before = system.get_state().numpy().copy()
    refused(lambda: system.set_state(state), "set_state")
    np.testing.assert_array_equal(system.get_state().numpy(), before)


@HOSTILE
@given(max_iter=not_a_count.filter(lambda v: v is not None),
       tol=st.one_of(not_a_number_but_none, not_finite, st.floats(max_value=0.0, allow_nan=False),
                                           st.floats(min_value=1.0, allow_infinity=False)))
def test_hostile_implicit_options(max_iter, tol):
    refused(lambda: pd.ImplicitEuler(max_iter=max_iter), "max_iter")
    refused(lambda: pd.ImplicitEuler(tol=tol), "tol")
    refused(lambda: pd.ImplicitEuler(check_every=max_iter), "check_every")


@HOSTILE
@given(value=st.one_of(not_a_number_but_none, not_finite, st.floats(max_value=-1e-300, allow_nan=False)),
       which=st.sampled_from(["rtol", "atol"]), cls=st.sampled_from([pd.RK45, pd.DOP853]))
def test_hostile_adaptive_tolerances(value, which, cls):
    refused(lambda: cls(**{which: value}), which)  # (None: the default)


@HOSTILE
@given(name=st.one_of(text.filter(lambda s: s not in pd.SOLVERS), st.none(), bools, objects, st.integers()))
def test_a_hostile_solver_name(name):
    refused(lambda: pd.make_solver(name), "solver")


# --- the builder, forces and colliders ------------------------------------------------------------


@HOSTILE
@given(v=not_a_vec3)
def test_hostile_vectors(v):
    b = pd.Builder()
    refused(lambda: (b.add_particle(position=v), b.build()))
    # (finiteness is the build's check, naming the particle; types and shapes are refused at once)
    b = pd.Builder()
    refused(lambda: (b.add_particle(position=(0, 0, 0), velocity=v), b.build()))
    refused(lambda: pd.Gravity(v), "gravity")
    refused(lambda: b.add_plane(v, (0, 1, 0)), "point")
    refused(lambda: b.add_plane((0, 0, 0), v), "normal")
    assert b.particle_count <= 1


@HOSTILE
@given(k=not_non_negative.filter(lambda v: v is not None), m=not_positive)
def test_hostile_parameters(k, m):
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    refused(lambda: (b.add_particle((0, 0, 0), mass=m), b.build()), "mass")  # (the build names the particle)
    b = pd.Builder()
    i, j = b.add_particle((0, 0, 0)), b.add_particle((1, 0, 0))
    refused(lambda: b.add_spring(i, j, k), "stiffness")
    refused(lambda: b.add_spring(i, j, 1.0, damping=k), "damping")
    refused(lambda: pd.Drag(k), "drag")
    refused(lambda: b.add_cloth_grid(3, 3, m), "spacing")
    refused(lambda: b.add_plane((0, 0, 0), (0, 1, 0), restitution=k if not isinstance(k, (int, float)) else -1.0),
            "restitution")
    assert b.particle_count == 2 and b.spring_count == 0


@HOSTILE
@given(n=not_a_count)
def test_hostile_counts_and_indices(n):
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    refused(lambda: b.add_cloth_grid(n, 3, 0.1))
    refused(lambda: b.nail(n if not isinstance(n, int) or isinstance(n, bool) else 10**6))
    refused(lambda: b.add_spring(0, n, 1.0) if not (isinstance(n, int) and not isinstance(n, bool)) else
            b.add_spring(0, 5, 1.0))
    assert b.particle_count == 1


@HOSTILE
@given(collider=st.one_of(not_a_number, st.sampled_from(["plane", pd.Gravity((0, 0, 0)), pd.Planes]), st.integers()))
def test_a_hostile_collider(collider):
    refused(lambda: pd.Builder().add_collider(collider), "collider")


@HOSTILE
@given(force=st.one_of(not_a_number, st.sampled_from(["gravity", pd.Gravity, pd.Planes()])))
def test_a_hostile_force(force):
    refused(lambda: pd.Builder().add_force(force), "force")


@HOSTILE
@given(device=st.one_of(text.filter(lambda s: s not in ("cpu", "cuda") and not s.startswith("cuda")),
                        st.integers(), objects),
       precision=st.one_of(text.filter(lambda s: s not in ("float32", "float64")), st.none(), st.integers(), objects))
def test_a_hostile_device_or_precision(device, precision):
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    refused(lambda: b.build(device=device), "device")
    refused(lambda: b.build(precision=precision), "precision")


# --- recordings -----------------------------------------------------------------------------------


@HOSTILE
@given(path=st.one_of(st.integers(), st.floats(), bools, objects, st.just("")),
       other=st.one_of(not_a_number_but_none, st.integers()), dt=not_positive,
       steps=st.one_of(not_a_number, st.integers(max_value=-1), st.floats()))
def test_a_hostile_recording_makes_no_file(system, tmp_path_factory, path, other, dt, steps):
    where = tmp_path_factory.mktemp("rec")
    cwd = os.getcwd()
    os.chdir(where)
    try:
        refused(lambda: pd.Recorder(path, system), "path")
        refused(lambda: pd.Recorder("a.rrd", other), "system")
        refused(lambda: pd.record(system, other, 1e-4, 1, "b.rrd"), "solver")
        refused(lambda: pd.record(system, pd.SymplecticEuler(), dt, 1, "c.rrd"), "dt")
        refused(lambda: pd.record(system, pd.SymplecticEuler(), 1e-4, steps, "d.rrd"), "steps")
        assert os.listdir(where) == []
    finally:
        os.chdir(cwd)


# --- the sandbox ----------------------------------------------------------------------------------


@HOSTILE
@given(value=not_positive, which=st.sampled_from(["mass", "stiffness", "frame_dt"]), solver=not_a_solver)
def test_a_hostile_sandbox(value, which, solver):
    refused(lambda: Sandbox(**{which: value}), which)
    if not isinstance(solver, str):  # a name is made into a solver, or refused as unknown
        refused(lambda: Sandbox(solver=solver), "solver")
    refused(lambda: Sandbox(substeps=value if not isinstance(value, int) or isinstance(value, bool) else 0),
            "substeps")


@HOSTILE
@given(x=st.one_of(not_a_number, not_finite))
def test_hostile_sandbox_edits(x):
    sb = Sandbox(gravity=0.0, drag=0.0, floor=None)
    refused(lambda: sb.create(x, 0.0))
    refused(lambda: sb.create(0.0, x))
    assert sb.particle_count == 0


# --- the command line -----------------------------------------------------------------------------


@settings(HOSTILE, max_examples=25)
@given(option=st.sampled_from(["--dt", "--steps", "--duration", "--every", "--size", "--rtol", "--atol"]),
       value=st.sampled_from(["nan", "inf", "-inf", "abc", "", "1e999", "0", "-1", "None", "0x10", "9" * 40]))
def test_hostile_command_line_options(option, value):
    if option in ("--size",) and value in ("0x10",):
        value = "abc"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli_main(["run", "hanging-cloth", option, value, "--steps" if option != "--steps" else "--every",
                             "1", "--quiet"])
        except SystemExit as e:  # argparse's refusal of a malformed value
            code = e.code
    assert code == 2, (option, value, err.getvalue())
    assert "Traceback" not in err.getvalue()
    assert option in err.getvalue() or option.lstrip("-") in err.getvalue(), err.getvalue()


def test_the_profile_is_small():
    assert HOSTILE.max_examples <= 50 and HOSTILE.derandomize and not math.isnan(0.0)
