"""The validation layer (particledyn/validate.py) and what it holds at every entry point.

Oracles: the type and value each check promises (a wrong value is refused with a SceneError that
names the item and the value; a right one passes and is returned unchanged), NumPy's own float32
arithmetic (what a coordinate far from the origin resolves), Python's exact integers (int64 bounds,
memory estimates) and tracemalloc (a refused size allocates nothing).
"""

import math
import tracemalloc

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn import validate
from particledyn.precision import resolve_precision
from particledyn.scenefile import load_scene, parse_scene

F32, F64 = resolve_precision("float32"), resolve_precision("float64")
BIG = 2**70  # beyond int64, as a TOML or Python integer can be


def refused(match, fn, *args, **kwargs):
    with pytest.raises(pd.SceneError, match=match):
        fn(*args, **kwargs)


# --- the checks themselves --------------------------------------------------------------------------


@pytest.mark.parametrize("value, ok", [
    (1, True), (2.5, True), (np.float32(0.5), True), (np.int64(3), True), (np.array(1.5), True),
    (True, False), (np.True_, False), ("1", False), (None, False), ([1.0], False), (1j, False),
])
def test_number_takes_ints_and_floats_only(value, ok):
    if ok:
        assert validate.number(value, "x") == float(value)
    else:
        refused(r"^x must be a number, got ", validate.number, value, "x")


def test_scalar_bounds_both_sides():
    assert validate.scalar(0.0, "k", minimum=0.0) == 0.0
    assert validate.scalar(1.0, "e", minimum=0.0, maximum=1.0) == 1.0
    refused(r"^k must be >= 0, got -1e-300$", validate.scalar, -1e-300, "k", minimum=0.0)
    refused(r"^e must be <= 1, got 1.0000001$", validate.scalar, 1.0000001, "e", maximum=1.0)
    refused(r"^k must be finite, got nan$", validate.non_negative, math.nan, "k")
    refused(r"^k must be finite, got inf$", validate.finite, math.inf, "k")
    refused(r"must be a finite number", validate.finite, 10**400, "k")
    assert validate.positive(1e-300, "h") == 1e-300
    refused(r"^h must be > 0, got 0$", validate.positive, 0, "h")


@pytest.mark.parametrize("value", ["false", "true", 0, 1, None, [True]])
def test_boolean_refuses_anything_but_true_and_false(value):
    refused(r"^flag must be true or false, got ", validate.boolean, value, "flag")


def test_boolean_accepts_python_and_numpy_bools():
    assert validate.boolean(False, "flag") is False and validate.boolean(np.True_, "flag") is True


@pytest.mark.parametrize("value, message", [
    (2.7, "must be an integer, got 2.7"), (3.0, "must be an integer, got 3.0"), (True, "must be an integer, got True"),
    ("3", "must be an integer, got '3'"), (BIG, "is beyond the 64-bit integer range"),
    (2**63, "is beyond the 64-bit integer range"), (-2**63 - 1, "is beyond the 64-bit integer range"),
    (1, "must be >= 2, got 1"),
])
def test_count_is_an_int64_integer(value, message):
    refused("^n " + message, validate.count, value, "n", minimum=2)


def test_count_accepts_numpy_integers_at_the_int64_bounds():
    assert validate.count(np.int32(7), "n") == 7
    assert validate.count(2**63 - 1, "n") == 2**63 - 1
    assert validate.count(np.uint64(5), "n") == 5


@pytest.mark.parametrize("value, message", [
    (1.5, "must be integers, got 1.5"), (np.array([0.0, 2.0]), "must be integers, got 0.0"),
    (True, "must be integers, got True"), ([0, True], "must be integers, got True"), ("1", "must be integers, got '1'"),
    ([[0, 1], [2]], "must be integers"), ([BIG], "are beyond the 64-bit integer range"),
    (np.array([2**63], dtype=np.uint64), "are beyond the 64-bit integer range"), ([None], "must be integers"),
])
def test_indices_are_integers_only(value, message):
    refused("^nail " + message, validate.indices, value, "nail")


def test_indices_range_and_dtypes():
    np.testing.assert_array_equal(validate.indices([2, 0], "i", 3), [2, 0])
    np.testing.assert_array_equal(validate.indices(np.array([1], dtype=np.uint8), "i", 3), [1])
    assert validate.indices([], "i", 3).dtype == np.int64
    refused(r"^nail: particle 3 does not exist \(particle_count = 3\)$", validate.indices, [0, 3], "nail", 3)
    refused(r"^nail: particle -1 does not exist", validate.indices, -1, "nail", 3)
    assert validate.indices([[0, 1], [1, 2]], "ends", shape=(-1, 2)).shape == (2, 2)
    refused(r"^ends must have shape \(n, 2\), got \(3,\)$", validate.indices, [0, 1, 2], "ends", shape=(-1, 2))


@pytest.mark.parametrize("value, message", [
    ((0, 1), "must be a 3-vector"), ((0, np.nan, 0), "must be finite"), ((0, True, 0), "must be a 3-vector"),
    ("abc", "must be a 3-vector"), ([[0, 1, 0]], "must be a 3-vector"), ((0, 0, 0), "must be non-zero"),
])
def test_vec3(value, message):
    refused("^axis " + message, validate.vec3, value, "axis", nonzero=True)
    np.testing.assert_array_equal(validate.vec3([0, 2, 0], "axis"), [0.0, 2.0, 0.0])


def test_vec3s_and_reals_shapes_and_types():
    assert validate.vec3s((1, 2, 3), 4, "v").shape == (4, 3)
    refused(r"^v must have shape \(2, 3\)", validate.vec3s, np.zeros((3, 3)), 2, "v")
    refused(r"^v must be an array of 3-vectors", validate.vec3s, [[0, 0, 0], [1, 1]], None, "v")
    refused(r"^v must be finite", validate.vec3s, [[0, 0, np.inf]], None, "v")
    np.testing.assert_array_equal(validate.reals(2, 3, "m"), [2.0, 2.0, 2.0])
    refused(r"^m must be a number or 2 numbers, got \[True, True\]", validate.reals, [True, True], 2, "m")
    refused(r"^m must be a number or 2 numbers", validate.reals, [1.0, True], 2, "m")  # mixed: NumPy would make 1.0
    refused(r"^m must be a number or have 3 values, got shape \(2,\)", validate.reals, [1, 2], 3, "m")


def test_each_names_the_item_by_global_index():
    validate.each(np.array([0.0, 1.0]), "spring", "stiffness")
    refused(r"^spring 12 has stiffness -5.0 \(must be finite and >= 0\)$", validate.each, np.array([1.0, -5.0]),
            "spring", "stiffness", first=11)
    refused(r"^angle spring 0 has rest angle 4.0", validate.each, np.array([4.0]), "angle spring", "rest angle",
            maximum=np.pi)


def test_elements_out_of_range_and_repeated():
    validate.elements(np.array([[0, 1], [1, 2]]), 3, "spring")
    refused(r"^spring 6 joins particle 1 to particle 7, but there are only 3 particles$", validate.elements,
            np.array([[0, 1], [1, 7]]), 3, "spring", first=5)
    refused(r"^angle spring 1 uses particles \(2, 0, 2\): they must be distinct$", validate.elements,
            np.array([[0, 1, 2], [2, 0, 2]]), 3, "angle spring")


# --- precision: range and resolution -----------------------------------------------------------------


def test_in_range_both_sides():
    big32 = float(np.finfo(np.float32).max)
    validate.in_range(np.array([[0.0, big32, 0.0]]), F32, "particle", "position")
    refused(r"^particle 1 has position 1e\+39, beyond float32's range", validate.in_range,
            np.array([[0.0, 0, 0], [0, 1e39, 0]]), F32, "particle", "position")
    validate.in_range(np.array([1e39]), F64, "particle", "position")
    with np.errstate(over="ignore"):
        assert np.isinf(np.float32(1e39))  # what the check prevents: the value would become inf


def test_far_from_origin_criterion_both_sides():
    # float32 spacing at x: np.spacing(float32(x)); the criterion is spacing <= 1e-3 * shortest spring
    shortest = 0.1
    assert np.spacing(np.float32(1000.2)) <= validate.RESOLUTION * shortest < np.spacing(np.float32(1100.2))
    validate.resolution(np.array([[1000.2, 0, 0]]), shortest, F32)
    refused(r"^particle 0 is 1.1e\+03 m from the origin, where float32 resolves only 0.000122 m", validate.resolution,
            np.array([[1100.2, 0, 0]]), shortest, F32)
    validate.resolution(np.array([[1e7, 0, 0]]), shortest, F64)


def cloth_at(x0, precision, spacing=0.1):
    b = pd.Builder()
    grid = b.add_cloth_grid(4, 3, spacing, origin=(x0, 1.0, 0.0))
    b.nail(grid[0])
    b.add_force(pd.Gravity())
    return b.build(precision=precision)


def test_cloth_far_from_the_origin_is_refused_in_float32_with_advice():
    # NumPy's float32 merges the particles of a 0.1 m cloth at 1e7 m: spacing there is 1 m
    assert np.float32(1e7) == np.float32(1e7 + 0.1)
    with pytest.raises(pd.SceneError, match=r"float32 resolves only 1 m.*use precision='float64' or move the origin"):
        cloth_at(1e7, "float32")
    s = cloth_at(1e7, "float64")
    assert len(np.unique(s.positions()[:, 0])) == 4  # float64 keeps the 4 columns apart
    cloth_at(1000.0, "float32")  # 1000.3 m: spacing 6.1e-5 m <= 1e-4 m
    with pytest.raises(pd.SceneError, match="float32 resolves only"):
        cloth_at(1100.0, "float32")  # spacing 1.2e-4 m > 1e-4 m


@pytest.mark.parametrize("make, message", [
    (lambda b: b.add_particle((0, 1e39, 0)), r"particle 1 has position 1e\+39, beyond float32's range"),
    (lambda b: b.add_particle((0, 0, 0), (-1e39, 0, 0)), r"particle 1 has velocity -1e\+39, beyond float32"),
    (lambda b: b.add_particle((0, 0, 0), mass=1e-40), r"particle 1 has inverse mass 1e\+40, beyond float32"),
    (lambda b: b.add_particle((0, 0, 0), mass=1e39), r"particle 1 has mass 1e\+39, beyond float32"),
    (lambda b: (b.add_particle((1, 0, 0)), b.add_spring(0, 1, 1e39)), r"spring 0 has stiffness 1e\+39, beyond float32"),
    (lambda b: b.add_force(pd.Gravity((0, -1e39, 0))), r"gravity g -1e\+39, beyond float32's range"),
    (lambda b: b.add_force(pd.Drag(1e40)), r"drag k 1e\+40, beyond float32's range"),
    (lambda b: b.add_plane((0, -1e39, 0), (0, 1, 0)), r"planes points -1e\+39, beyond float32's range"),
])
def test_values_beyond_float32_are_refused_at_build_and_fit_float64(make, message):
    b = pd.Builder()
    b.add_particle((0, 0, 0))
    make(b)
    with pytest.raises(pd.SceneError, match=message):
        b.build(precision="float32")
    s = b.build(precision="float64")
    assert np.all(np.isfinite(s.get_state().numpy()))


# --- types at every entry point ---------------------------------------------------------------------------


def two_particles():
    b = pd.Builder()
    b.add_particles([[0, 0, 0], [1, 0, 0]])
    return b


@pytest.mark.parametrize("call, message", [
    (lambda b: b.add_particle(position="abc"), "add_particle: position must be an array of 3-vectors"),
    (lambda b: b.add_particle((0, 0, 0), mass="1"), "add_particle: mass must be a number, got '1'"),
    (lambda b: b.add_particle((0, 0, 0), mass=True), "add_particle: mass must be a number, got True"),
    (lambda b: b.add_particles([[0, 0]]), r"add_particles: positions must have shape \(n, 3\)"),
    (lambda b: b.add_particles([[0, 0, 0]], masses=[1.0, 2.0]), "add_particles: masses must be a number or have 1"),
    (lambda b: b.add_particles([[0, 0, 0]], masses=[True]), "add_particles: masses must be a number or 1 numbers"),
    (lambda b: b.add_particles([[0, 0, 0]], [[0, 0]]), r"add_particles: velocities must have shape \(1, 3\)"),
    (lambda b: b.add_spring(0.0, 1, 1.0), "add_spring: i must be an integer, got 0.0"),
    (lambda b: b.add_spring(0, True, 1.0), "add_spring: j must be an integer, got True"),
    (lambda b: b.add_spring(0, 1, "stiff"), "add_spring: stiffness must be a number"),
    (lambda b: b.add_spring(0, 1, 1.0, rest_length=[1.0]), "add_spring: rest_length must be a number"),
    (lambda b: b.add_springs([0], [1], [[1.0]]), "add_springs: stiffness must be a number or have 1 values"),
    (lambda b: b.add_springs([0], [1.0], 1.0), "add_springs: j must be integers, got 1.0"),
    (lambda b: b.add_springs([0], [BIG], 1.0), "add_springs: j are beyond the 64-bit integer range"),
    (lambda b: b.add_angle_springs([0], [1.0], [0], 1.0), "add_angle_springs: b must be integers"),
    (lambda b: b.add_angle_springs([0], [1], [0], 1.0), r"angle spring 0 uses particles \(0, 1, 0\): they must be distinct"),
    (lambda b: b.add_angle_springs([0], [1], [2], -1.0), "add_angle_springs: a, b and c|angle spring 0 uses particles"),
    (lambda b: b.nail(1.5), "nail must be integers, got 1.5"),
    (lambda b: b.nail(True), "nail must be integers, got True"),
    (lambda b: b.nail("0"), "nail must be integers, got '0'"),
    (lambda b: b.nail(np.uint64(2**63)), "nail are beyond the 64-bit integer range"),
    (lambda b: b.add_cloth_grid(2.7, 3.9, 0.1), "cloth grid nx must be an integer, got 2.7"),
    (lambda b: b.add_cloth_grid(3, True, 0.1), "cloth grid ny must be an integer, got True"),
    (lambda b: b.add_cloth_grid(3, 3, "0.1"), "cloth grid spacing must be a number"),
    (lambda b: b.add_cloth_grid(3, 3, 0.1, origin=(0, 0)), "cloth grid origin must be a 3-vector"),
    (lambda b: b.add_cloth_grid(3, 3, 0.1, shear="false"), "cloth grid shear must be true or false, got 'false'"),
    (lambda b: b.add_cloth_grid(3, 3, 0.1, plane=["xz"]), "cloth grid plane must be one of"),
    (lambda b: b.add_cloth_grid(3, 3, 0.1, stiffness=-1.0), "cloth grid stiffness must be >= 0, got -1.0"),
    (lambda b: b.add_cloth_grid(3, 3, 0.1, bend_stiffness="x"), "cloth grid bend_stiffness must be a number"),
    (lambda b: b.add_plane((0, 0, 0), "up"), "plane 0: normal must be a 3-vector"),
    (lambda b: b.add_plane((0, 0, 0), (0, 1, 0), restitution=True), "plane 0: restitution must be a number"),
    (lambda b: b.add_plane((0, 0, 0), (0, 1e-200, 0)), "plane 0: normal must have a finite, non-zero length"),
    (lambda b: b.add_force(pd.Gravity("down")), "gravity must be a 3-vector"),
    (lambda b: b.add_force(pd.Drag(True)), "drag coefficient must be a number, got True"),
    (lambda b: b.add_force(pd.Wind((1, 0))), "wind velocity must be a 3-vector"),
    (lambda b: b.add_force(pd.Vortex((0, 0, 0), axis=(0, 0, 0))), "vortex axis must be non-zero"),
    (lambda b: b.add_force(pd.MouseSpring(stiffness="50")), "mouse spring stiffness must be a number"),
    (lambda b: pd.Springs([0, 1, 1], 1.0, 0.0, 1.0), r"springs: ends must have shape \(n, 2\)"),
    (lambda b: pd.Springs([[0.0, 1.0]], 1.0, 0.0, 1.0), "springs: ends must be integers, got 0.0"),
])
def test_builder_and_force_arguments_refuse_the_wrong_type(call, message):
    refused(message, call, two_particles())


def test_integer_types_that_pass():
    b = pd.Builder()
    grid = b.add_cloth_grid(np.int32(3), np.int64(2), 0.1)
    assert grid.shape == (2, 3)  # 3 columns, 2 rows, as asked (never rounded)
    b.nail(np.array([0, 2], dtype=np.uint16))
    b.add_spring(np.int64(0), np.int8(4), 1.0)
    s = b.build()
    np.testing.assert_array_equal(np.flatnonzero(s.nailed), [0, 2])


def test_system_nail_and_unnail_refuse_floats_and_bools():
    s = two_particles().build()
    for bad, message in [(1.5, "nail must be integers, got 1.5"), (True, "nail must be integers, got True"),
                         ([0.0], "nail must be integers, got 0.0"), (2, r"nail: particle 2 does not exist")]:
        refused(message, s.nail, bad)
    assert not s.nailed.any()  # nothing nailed by a refused call (nail(1.5) used to nail particle 1)
    refused("unnail must be integers, got True", s.unnail, True)
    s.nail(np.int64(1))
    np.testing.assert_array_equal(s.nailed, [False, True])


def test_mouse_spring_grab_checks_the_index():
    b = two_particles()
    b.add_force(pd.MouseSpring())
    mouse = b.build().forces[0]
    refused("mouse spring: grab must be an integer, got 1.5", mouse.grab, 1.5, (0, 0, 0))
    refused(r"mouse spring: grab: particle 2 does not exist", mouse.grab, 2, (0, 0, 0))
    refused("mouse spring target must be finite", mouse.grab, 1, (0, np.nan, 0))


# --- set_state --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["warp", "warp-vec3", "numpy"])
def test_set_state_refuses_nan_and_keeps_the_state(kind):
    s = two_particles().build()
    before = s.get_state().numpy()
    y = before.copy()
    y[9 + 1] = np.nan  # the y velocity of particle 1 (state: x0 x1 v0 v1)
    state = {"warp": lambda: wp.array(y, dtype=wp.float32), "numpy": lambda: y,
             "warp-vec3": lambda: wp.array(y.reshape(-1, 3), dtype=wp.vec3f)}[kind]()
    refused(r"set_state: component 10 \(the velocity of particle 1\) is not finite", s.set_state, state)
    np.testing.assert_array_equal(s.get_state().numpy(), before)


def test_set_state_refuses_values_beyond_the_precision():
    s = two_particles().build(precision="float32")
    y = np.zeros(12)
    y[4] = 1e39
    refused(r"set_state: component 4 \(the position of particle 1\) is not finite in float32, got 1e\+39",
            s.set_state, y)
    two_particles().build(precision="float64").set_state(y)


def test_blow_up_inside_a_step_is_still_an_instability_error():
    b = two_particles()
    b.add_spring(0, 1, 1e6, rest_length=0.5)
    s = b.build()
    with pytest.raises(pd.InstabilityError):
        s.run(pd.Euler(), 0.1, 200)


# --- sizes ------------------------------------------------------------------------------------------------


def test_memory_estimate_both_sides_of_a_limit():
    need = 1000 * validate.PARTICLE_BYTES + 3000 * validate.SPRING_BYTES
    validate.memory("scene", 1000, 3000, limit=need)
    refused(r"^scene: 1,000 particles and 3,000 springs need about 0.000736 GB, more than the 0.000736 GB",
            validate.memory, "scene", 1000, 3000, limit=need - 1)


def allocated_by(fn):
    tracemalloc.start()
    try:
        fn()
    except pd.SceneError as e:
        error = e
    else:
        error = None
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return error, peak


def test_huge_cloth_is_refused_before_allocation():
    error, peak = allocated_by(lambda: pd.Builder().add_cloth_grid(10**6, 10**6, 0.1))
    assert error is not None and "cloth grid 1000000 x 1000000: 1,000,000,000,000 particles" in str(error)
    assert " GB, more than the " in str(error)
    assert peak < 1_000_000  # nothing of the 256 TB was allocated


def test_huge_counts_in_scene_files_are_refused_before_allocation(tmp_path):
    for text, message in [
        ("[[particles]]\nrandom = { count = 1000000000000, low = [0, 0, 0], high = [1, 1, 1] }\n",
         r"\[\[particles\]\]\[0\].random.count = 1,000,000,000,000: 1,000,000,000,000 particles .* GB"),
        ("[[particles]]\nline = { start = [0, 0, 0], end = [1, 0, 0], count = 1000000000000 }\n", r"line.count .* GB"),
        ("[[grids]]\nnx = 1000000\nny = 1000000\nspacing = 0.1\n", r"\[\[grids\]\]\[0\]: cloth grid 1000000 x 1000000"),
    ]:
        path = tmp_path / "huge.toml"
        path.write_text(text)
        error, peak = allocated_by(lambda: load_scene(path))
        assert error is not None and __import__("re").search(message, str(error)), str(error)
        assert str(error).startswith("huge.toml: ") and peak < 5_000_000


# --- scene files ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, message", [
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\nmasses = [true, true]\n",
     "[[particles]][0].masses must be a number or a list of numbers, got [True, True]"),
    ("[[particles]]\nposition = [0, 0, 0]\nmass = true\n", "[[particles]][0].mass must be a number, got True"),
    ("[[particles]]\nposition = [0, 0, 0]\nnail = \"false\"\n", "[[particles]][0].nail must be integers, got 'false'"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\nnail = [1.0]\n", "[[particles]][0].nail must be integers"),
    ("[[particles]]\nposition = [0, 0, true]\n", "[[particles]][0].position must be a 3-vector"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0]]\n", "[[particles]][0].positions must be an array of 3-vectors"),
    ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nshear = \"false\"\n", "[[grids]][0].shear must be true or false"),
    ("[[grids]]\nnx = true\nny = 3\nspacing = 0.1\n", "[[grids]][0].nx must be an integer, got True"),
    ("[[grids]]\nnx = 100000000000000000000\nny = 3\nspacing = 0.1\n",
     "[[grids]][0].nx is beyond the 64-bit integer range"),
    ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nnail = [[0, true]]\n", "[[grids]][0].nail [row, column] pairs must be"),
    ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nnail = [[0, 1, 2]]\n", "[[grids]][0].nail [row, column] pairs must have"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n[[springs]]\ni = 0\nj = 100000000000000000000\nstiffness = 1\n",
     "[[springs]][0].j are beyond the 64-bit integer range"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n[[springs]]\ni = 0\nj = 1\nstiffness = [1, true]\n",
     "[[springs]][0].stiffness must be a number or a list of numbers"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n[[springs]]\ni = 0\nj = 1\nstiffness = nan\n",
     "[[springs]][0].stiffness must be finite, got nan"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[nails]]\ni = 0.0\n", "[[nails]][0].i must be integers, got 0.0"),
    ("[scene]\nsteps = 100000000000000000000\n[[particles]]\nposition = [0, 0, 0]\n",
     "[scene].steps is beyond the 64-bit integer range"),
    ("[scene]\nseed = 1.5\n[[particles]]\nposition = [0, 0, 0]\n", "[scene].seed must be an integer, got 1.5"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[planes]]\nnormal = [0, 1, 0]\nfriction = \"0.2\"\n",
     "[[planes]][0].friction must be a number, got '0.2'"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[forces]]\ntype = \"drag\"\nk = -1\n", "[[forces]][0].k must be >= 0, got -1"),
])
def test_scene_file_keys_refuse_the_wrong_type(text, message):
    import tomllib

    with pytest.raises(pd.SceneError) as e:
        parse_scene(tomllib.loads(text), "s.toml")
    assert str(e.value).startswith("s.toml: " + message), str(e.value)


SOLVER_SCENE = "[scene]\nsolver = \"{solver}\"\n{options}\n[[particles]]\nposition = [0, 1, 0]\n"


def scene_with(solver, options):
    import tomllib

    return parse_scene(tomllib.loads(SOLVER_SCENE.format(solver=solver, options=options)), "s.toml")


def test_scene_file_tolerances_reach_make_solver():
    scene = scene_with("rk45", "rtol = 1e-3\natol = 1e-5")
    assert scene.solver_options == {"rtol": 1e-3, "atol": 1e-5}
    solver = pd.make_solver(scene.solver, **scene.solver_options)
    assert (solver.rtol, solver.atol) == (1e-3, 1e-5)
    assert scene_with("rk45", "").solver_options == {}


@pytest.mark.parametrize("solver, options, message", [
    ("verlet", "rtol = 1e-3", r"\[scene\].rtol does not apply to solver 'verlet' \(rtol and atol are the tolerances "
                              r"of the adaptive solvers: rk45"),
    ("rk45", "rtol = \"1e-3\"", r"\[scene\].rtol must be a number, got '1e-3'"),
    ("rk45", "atol = -1e-6", r"\[scene\].atol must be >= 0, got -1e-06"),
    ("rk45", "rtol = true", r"\[scene\].rtol must be a number, got True"),
    ("rk45", "rtol = 0\natol = 0", r"\[scene\]: rk45: rtol and atol"),
])
def test_scene_file_tolerances_are_checked(solver, options, message):
    with pytest.raises(pd.SceneError, match="^s.toml: " + message):
        scene_with(solver, options)


def test_cli_runs_a_scene_file_with_its_tolerances(tmp_path, monkeypatch):
    from particledyn import cli, solvers

    made = []
    real = solvers.make_solver

    def spy(name, **options):
        made.append((name, options))
        return real(name, **options)

    monkeypatch.setattr(solvers, "make_solver", spy)
    path = tmp_path / "tol.toml"
    path.write_text(SOLVER_SCENE.format(solver="rk45", options="rtol = 1e-3\natol = 1e-5\nsteps = 2"))
    assert cli.main(["run", str(path), "--quiet"]) == 0
    assert ("rk45", {"rtol": 1e-3, "atol": 1e-5}) in made
