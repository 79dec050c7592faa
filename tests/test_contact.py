"""Self-contact (``Builder.self_contact``): the pair law against its closed form, the spring-graph
exclusions against a NumPy breadth-first oracle, two cloth patches dropped on each other, the fast
path against the reference bit for bit on the CPU, determinism, and bad input."""

import os

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.forces.contact import exclusion_lists

H, K, C = 0.04, 800.0, 0.3


def pair_force(xi, xj, vi, vj, h=H, k=K, c=C):
    """The closed form: f_i = [k (h - d) - c (v_ij . n)] n for d < h, else 0."""
    dx = np.asarray(xi, float) - np.asarray(xj, float)
    d = np.linalg.norm(dx)
    if d >= h:
        return np.zeros(3)
    n = dx / d
    return (k * (h - d) - c * np.dot(np.subtract(vi, vj), n)) * n


def forces(system):
    """The force on each particle [N] from deriv_eval (unit masses: f = vdot)."""
    return system.deriv_eval().numpy().reshape(2, -1, 3)[1].astype(np.float64)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_pair_force_against_its_closed_form(precision):
    x = np.array([[0.0, 0.0, 0.0], [0.01, 0.02, -0.005], [0.3, 0.0, 0.0], [0.3 + 0.9 * H, 0.0, 0.0]])
    v = np.array([[0.5, -1.0, 0.0], [0.0, 0.2, 0.1], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = pd.Builder()
    b.add_particles(x, v, 1.0)
    b.self_contact(H, stiffness=K, damping=C)
    system = b.build("cpu", precision)
    got = forces(system)
    want = np.array([pair_force(x[0], x[1], v[0], v[1]), pair_force(x[1], x[0], v[1], v[0]),
                     pair_force(x[2], x[3], v[2], v[3]), pair_force(x[3], x[2], v[3], v[2])])
    rtol = 1e-5 if precision == "float32" else 1e-11
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * K * H)
    assert np.array_equal(got[0], -got[1]) and np.array_equal(got[2], -got[3])  # antisymmetric, bit for bit
    # the conservative part's energy: 1/2 k (h - d)^2 per pair
    d = [np.linalg.norm(x[0] - x[1]), np.linalg.norm(x[2] - x[3])]
    assert system.potential_energy() == pytest.approx(sum(0.5 * K * (H - di) ** 2 for di in d), rel=rtol)


def test_particles_beyond_the_thickness_feel_nothing_and_coincident_ones_separate():
    b = pd.Builder()
    b.add_particles([[0.0, 0.0, 0.0], [H * 1.0001, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    b.self_contact(H, stiffness=K)
    got = forces(b.build("cpu", "float64"))
    assert np.array_equal(got[:2], np.zeros((2, 3)))
    np.testing.assert_allclose(got[2:], [[0.0, -K * H, 0.0], [0.0, K * H, 0.0]], rtol=1e-12)


def rings_oracle(pairs, n, rings):
    """Particles within `rings` hops, by breadth-first search on a dense adjacency (small n only)."""
    adjacency = np.zeros((n, n), dtype=bool)
    adjacency[pairs[:, 0], pairs[:, 1]] = adjacency[pairs[:, 1], pairs[:, 0]] = True
    reach, frontier = adjacency.copy(), adjacency.copy()
    for _ in range(rings - 1):
        frontier = (frontier.astype(int) @ adjacency.astype(int)) > 0
        reach |= frontier
    np.fill_diagonal(reach, False)
    return reach


@pytest.mark.parametrize("rings", [1, 2, 3])
def test_exclusion_lists_are_the_particles_within_n_rings(rings):
    rng = np.random.default_rng(rings)
    n = 40
    pairs = rng.integers(0, n, size=(60, 2))
    offsets, excluded = exclusion_lists(pairs, n, rings)
    want = rings_oracle(pairs, n, rings)
    for i in range(n):  # (a test's loop over 40 particles)
        row = excluded[offsets[i]:offsets[i + 1]]
        assert np.array_equal(row, np.flatnonzero(want[i])), i
        assert np.all(np.diff(row) > 0)


@pytest.mark.parametrize("rings", [1, 2])
def test_no_force_between_spring_joined_particles(rings):
    # a chain 0-1-2 folded so all three are within h of each other; 3 is free, near 0
    x = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.01, 0.015, 0.0], [-0.01, -0.01, 0.0]])

    def scene(contact):
        b = pd.Builder()
        b.add_particles(x)
        b.add_springs([0, 1], [1, 2], 50.0)
        if contact:
            b.self_contact(H, stiffness=K, rings=rings)
        return forces(b.build("cpu", "float64"))

    contact = scene(True) - scene(False)
    joined = [(0, 1), (1, 2)] + ([(0, 2)] if rings >= 2 else [])
    want = np.zeros((4, 3))
    for i in range(4):
        for j in range(4):
            if i != j and (min(i, j), max(i, j)) not in joined:
                want[i] += pair_force(x[i], x[j], 0, 0, c=0.0)
    np.testing.assert_allclose(contact, want, atol=1e-9)
    if rings == 1:
        assert np.linalg.norm(contact[2]) > 1.0  # 0 and 2 are two hops apart: they do touch


SPACING, DT = 0.05, 1e-3


def two_patches(precision="float32", contact=True, nx=5):
    """Patch A nailed flat at y = 0; patch B above it (offset by half a cell), falling on it."""
    b = pd.Builder()
    a = b.add_cloth_grid(nx, nx, SPACING, origin=(0.0, 0.0, 0.0), mass=0.01, stiffness=200.0, damping=0.05)
    b.nail(a.reshape(-1))
    top = b.add_cloth_grid(nx, nx, SPACING, origin=(0.02, 0.06, 0.02), mass=0.01, stiffness=200.0, damping=0.05)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    if contact:
        b.self_contact(H, stiffness=K, damping=0.05)
    return b.build("cpu", precision), a.reshape(-1), top.reshape(-1)


def closest(system, a, b):
    x = system.positions().astype(np.float64)
    return np.linalg.norm(x[a][:, None, :] - x[b][None, :, :], axis=2).min()


def test_two_patches_dropped_on_each_other_stay_apart_by_about_the_thickness():
    system, a, top = two_patches()
    solver = pd.SymplecticEuler()
    gaps = []
    for _ in range(30):
        system.run(solver, DT, 10)
        gaps.append(closest(system, a, top))
    assert min(gaps) > 0.6 * H, min(gaps)  # never closer than 0.6 h
    assert gaps[-1] < 1.1 * H  # it landed: resting on A at about h
    y = system.positions()[top, 1]
    assert y.min() > 0.0 and y.max() < 1.5 * H  # on A: above its plane (over its cells' hollows), not bounced off
    contact = system.forces[-1]
    assert 1 < contact.rebuilds < 300  # rebuilt when a particle moved margin / 2, not every step

    bare, a, top = two_patches(contact=False)  # the oracle that contact did it: without, B falls through
    for _ in range(300):
        solver.step(bare, DT)
    assert bare.positions()[top, 1].max() < -0.05


def state(system):
    return np.concatenate([system.positions(), system.velocities()])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_fast_path_equals_the_reference_bit_for_bit_and_runs_are_deterministic(precision):
    ref, _, _ = two_patches(precision, nx=4)
    solver = pd.SymplecticEuler()
    for _ in range(120):
        solver.step(ref, DT)
    runs = []
    for _ in range(2):
        fast, a, top = two_patches(precision, nx=4)
        for steps in (50, 1, 69):
            fast.run(solver, DT, steps)
        assert fast.stepper(solver, DT).fused
        runs.append(state(fast))
    assert closest(fast, a, top) < 1.5 * H  # they touched
    assert np.array_equal(runs[0], state(ref)), np.abs(runs[0] - state(ref)).max()
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize("name", ["rk4", "rk45"])
def test_multi_stage_and_adaptive_solvers_keep_the_reference_bits(name):
    # RK4: four evaluations a step, each at its stage's positions (fused); RK45: the fused derivative
    # (system.derivative) inside the solver's own step; both rebuild the grid through `prepare`
    ref, _, _ = two_patches(nx=3)
    solver = pd.make_solver(name)
    for _ in range(110):
        solver.step(ref, DT)
    fast, a, top = two_patches(nx=3)
    fast.run(solver, DT, 110)
    assert closest(fast, a, top) < 1.2 * H  # they touched
    assert np.array_equal(state(fast), state(ref)), np.abs(state(fast) - state(ref)).max()


@pytest.mark.parametrize("value", [-0.01, 0.0, float("nan"), float("inf")])
def test_bad_thickness_is_a_scene_error_naming_it(value):
    with pytest.raises(pd.SceneError, match="self_contact: thickness"):
        pd.Builder().self_contact(value)


@pytest.mark.parametrize("key, value", [("stiffness", -1.0), ("stiffness", float("nan")), ("damping", -0.5),
                                        ("rings", 0), ("margin", 0.0)])
def test_bad_parameters_are_scene_errors_naming_them(key, value):
    with pytest.raises(pd.SceneError, match=f"self_contact: {key}"):
        pd.Builder().self_contact(0.01, **{key: value})


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_fused_step_with_self_contact_compiles_for_sm90(precision, tmp_path):
    from particledyn.fused import compose
    from particledyn.kernels import fused as sk
    from particledyn.kernels.solvers import symplectic

    system, _, _ = two_patches(precision, nx=3)
    ev = sk.Evaluation(compose(system), system.precision, cpu=False)
    kernel = symplectic.make_symplectic_euler_step(ev)
    wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path / kernel.key, use_ptx=True)


# --- the first self-contact tests: a random cloud, two cloths on a floor ----------------------------

G = 9.81


def test_contact_force_matches_numpy_and_skips_spring_joined_pairs():
    rng = np.random.default_rng(2)
    x = rng.uniform(0.0, 0.1, size=(40, 3))
    h, k = 0.03, 500.0
    b = pd.Builder()
    b.add_particles(x, None, 0.01)
    joined = np.array([[0, 1], [2, 3], [4, 5], [1, 7]])
    b.add_springs(joined[:, 0], joined[:, 1], 0.0)  # zero-stiffness springs: only the exclusion
    b.self_contact(h, stiffness=k)
    system = b.build(precision="float64")
    f = system.deriv_eval().numpy().reshape(2, -1, 3)[1] * 0.01
    expect = np.zeros_like(x)
    skip = {tuple(p) for p in joined} | {tuple(p[::-1]) for p in joined}
    for i in range(len(x)):  # the oracle: all pairs
        for j in range(len(x)):
            r = x[i] - x[j]
            d = np.linalg.norm(r)
            if i != j and d < h and (i, j) not in skip:
                expect[i] += k * (h - d) * r / d
    np.testing.assert_allclose(f, expect, rtol=1e-10, atol=1e-12)
    assert np.abs(expect).max() > 0  # some pairs are in contact


def two_cloths(precision="float32"):
    b = pd.Builder()
    n, h = 6, 0.05
    b.add_cloth_grid(n, n, h, origin=(0.0, 0.02, 0.0), mass=0.002, stiffness=50.0, damping=0.01)
    b.add_cloth_grid(n, n, h, origin=(0.01, 0.2, 0.012), mass=0.002, stiffness=50.0, damping=0.01)
    b.add_force(pd.Gravity((0.0, -G, 0.0)))
    b.add_plane((0, 0, 0), (0, 1, 0), restitution=0.0, friction=0.5)
    b.self_contact(0.02, stiffness=200.0)
    return b.build(precision=precision), n * n


def test_two_cloths_dropped_on_each_other_stay_a_thickness_apart():
    system, half = two_cloths()
    solver = pd.SymplecticEuler()
    closest = []
    for _ in range(10):
        system.run(solver, 5e-4, 100)
        x = system.positions()
        d = np.linalg.norm(x[:half, None] - x[None, half:], axis=2)
        closest.append(d.min())
    assert x[half:, 1].mean() < 0.05  # the top cloth came down onto the bottom one
    # apart by the thickness, less the penalty's give under the cloth's weight (m g / k ~ 1e-4 m)
    assert min(closest) > 0.02 * 0.9


def test_self_contact_fast_path_equals_reference():
    fast, _ = two_cloths("float64")
    reference, _ = two_cloths("float64")
    assert fast.stepper(pd.SymplecticEuler(), 5e-4).fused
    fast.run(pd.SymplecticEuler(), 5e-4, 200)
    step = pd.SymplecticEuler()
    for _ in range(200):
        step.step(reference, 5e-4)
    np.testing.assert_array_equal(fast.positions(), reference.positions())


def test_a_batch_refuses_self_contact_in_words():
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1)
    b.self_contact(0.05)
    with pytest.raises(pd.SceneError, match="self-contact"):
        pd.Batch(b, worlds=2)
