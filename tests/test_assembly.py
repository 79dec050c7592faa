"""The assembled system matrix (particledyn/assembly.py) against the matrix-free Jacobian products."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.scenes import get_scene


def _cloth(size, precision="float64", seed=0):
    system = get_scene("hanging-cloth").builder(size=size).build(device="cpu", precision=precision)
    state = system.get_state()
    rng = np.random.default_rng(seed)
    y = state.numpy()
    y += 0.02 * rng.standard_normal(y.shape)  # off the rest state: stretched and compressed springs
    state.assign(y)
    return system, state


def test_assembled_matrix_equals_matrix_free_product():
    system, state = _cloth(12)
    n, h = system.particle_count, 0.02
    matrix = system.system_matrix(state, -h * h, -h)
    A = matrix.to_scipy()
    free = system.free.numpy()
    mass = system.mass.numpy()
    rng = np.random.default_rng(1)
    for _ in range(3):
        p = rng.standard_normal((n, 3)) * free[:, None]  # the PCG's vectors live in the free subspace
        q = wp.array(mass[:, None] * p, dtype=wp.vec3d, device="cpu")
        system.jacobian_product(state, wp.array(p, dtype=wp.vec3d, device="cpu"), -h * h, -h, q)
        expected = q.numpy() * free[:, None]
        got = (A @ p.reshape(-1)).reshape(n, 3) * free[:, None]
        assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()


def test_assembled_matrix_is_symmetric_and_filtered():
    system, state = _cloth(10)
    A = system.system_matrix(state, -1e-4, -1e-2).to_scipy().toarray()
    assert np.array_equal(A, A.T)
    nailed = np.flatnonzero(system.free.numpy() == 0.0)
    assert nailed.size == 2
    for i in nailed:  # a nailed row and column: only a positive multiple of I on the diagonal
        rows = A[3 * i:3 * i + 3]
        d = rows[:, 3 * i:3 * i + 3]
        assert np.array_equal(d, d[0, 0] * np.eye(3)) and d[0, 0] > 0.0
        assert np.count_nonzero(rows) == 3
    assert np.all(np.linalg.eigvalsh(A) > 0.0)


def _pair():
    b = pd.Builder()
    b.add_particle((0, 0, 0), mass=1.0)
    b.add_particle((1, 0, 0), mass=1.0)
    b.add_spring(0, 1, stiffness=10.0, damping=0.1)
    return b.build(device="cpu")


def test_a_force_without_couplings_gives_no_matrix():
    system = _pair()
    assert system.system_matrix(system.get_state(), -1e-4, -1e-2) is not None
    system = _pair()
    spring = next(f for f in system.forces if f.name == "springs")
    spring.jacobian_couplings = lambda s: None  # a force that cannot say what it couples
    assert system.system_matrix(system.get_state(), -1e-4, -1e-2) is None
    with pytest.raises(pd.SceneError, match="couplings"):
        system.run(pd.ImplicitEuler(preconditioner="multigrid"), 1e-2, 1)
