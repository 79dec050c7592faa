"""The V-cycle's block-of-threads row kernels (kernels/solvers/multigrid_rows.py, ``row_threads``):
the same V-cycle as the one-thread-a-row kernels (on the CPU a tile is one thread: the same bits),
and the implicit solve with them takes the same iterations."""

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.scenes import get_scene
from particledyn.solvers import multigrid as mgmod
from particledyn.solvers.multigrid import Multigrid


def test_block_rows_give_the_one_thread_rows_vcycle():
    system = get_scene("hanging-cloth").builder(size=24).build(device="cpu", precision="float32")
    state = system.get_state()
    h = 200.0 / system.omega_max()
    n = system.particle_count
    r = np.random.default_rng(2).standard_normal((n, 3)) * system.free.numpy()[:, None]
    got = []
    for threads in (1, 32):
        mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0], max_coarse=16,
                       row_threads=threads)
        assert len(mg.levels) >= 3
        z = wp.zeros(n, dtype=wp.vec3f, device="cpu")
        mg.apply(wp.array(r.astype(np.float32), dtype=wp.vec3f, device="cpu"), z)
        got.append(z.numpy())
    assert np.abs(got[0]).max() > 0.0
    assert np.array_equal(got[0], got[1])


def test_the_solve_with_block_rows_takes_the_same_iterations(monkeypatch):
    def iterations(threads):
        monkeypatch.setitem(mgmod.OPTIONS, "row_threads", threads)
        system = get_scene("hanging-cloth").builder(size=32).build(device="cpu")
        solver = pd.ImplicitEuler(preconditioner="multigrid")
        h = 200.0 / system.omega_max()
        out = []
        for _ in range(3):
            system.run(solver, h, 1)
            out.append(solver.last_iterations)
        return out, system.positions()

    (a, xa), (b, xb) = iterations(1), iterations(32)
    assert a == b and np.array_equal(xa, xb), (a, b)
