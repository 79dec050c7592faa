"""The shared-memory symplectic step's staged tables (particledyn.batch.compose_batch): which of the particle
terms' parameters a block copies into shared memory (small float tables: a spring set's ks, kd, rest per
class, gravity's g, drag's k; against the arrays' own sizes), world i against the same scene run alone
(the oracle), bit for bit, with and without staging, and, where CUDA compiles, the sm_90 code: the spring
walk's table reads from shared memory, the same floating-point operations in the same order."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn import batch as batch_module
from particledyn.bench import cloth_scene
from particledyn.kernels import batch as bk
from particledyn.precision import resolve_precision

DEVICE = "cpu"
VARY = {"stiffness_scale": np.array([0.5, 2.0]), "damping_scale": np.array([1.0, 0.5]),
        "gravity": np.array([[0.0, -9.81, 0.0], [1.0, -5.0, 0.0]]), "drag": np.array([0.0, 0.02])}


def scene(size: int = 17) -> pd.Builder:
    b = cloth_scene(size)  # 289 particles: its per-particle arrays are past STAGE_MAX_ELEMENTS
    b.add_force(pd.Drag(0.01))
    return b


def test_stageable_takes_small_float_tables_of_the_precision():
    p = resolve_precision("float32")
    n = batch_module.STAGE_MAX_ELEMENTS
    f32 = lambda *shape: wp.zeros(shape, dtype=wp.float32, device=DEVICE)  # noqa: E731
    assert batch_module._stageable(f32(3), p, False) == 3
    assert batch_module._stageable(f32(n), p, False) == n and batch_module._stageable(f32(n + 1), p, False) == 0
    assert batch_module._stageable(f32(4, 3), p, True) == 3  # a varied parameter: world w's row
    assert batch_module._stageable(f32(4, 3), p, False) == 0  # a 2-D parameter passed whole
    assert batch_module._stageable(wp.zeros(2, dtype=wp.vec3f, device=DEVICE), p, False) == 6
    assert batch_module._stageable(wp.zeros(3, dtype=wp.int32, device=DEVICE), p, False) == 0  # an ELL slot table
    assert batch_module._stageable(wp.zeros(3, dtype=wp.float64, device=DEVICE), p, False) == 0  # another precision
    assert batch_module._stageable(12, p, False) == 0  # a value


def test_the_spring_classes_gravity_and_drag_are_staged_the_slots_read_in_place(monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    comp = pd.Batch(scene(), 2, VARY, device=DEVICE, shared_state=True).shards[0].comp
    call = comp.source[comp.source.index("def particle_force_staged"):]
    springs = re.search(r"term0\(([^)]*)\)", call).group(1).split(", ")
    assert springs[:5] == ["F.t0_width", "F.t0_slots", "T.t0_ks", "T.t0_kd", "T.t0_rest"]
    assert "term1(T.t1_g," in call and "term2(T.t2_k," in call
    v = comp.value
    tables = (v.t0_ks, v.t0_kd, v.t0_rest, v.t1_g, v.t2_k)
    assert [a.ndim for a in tables] == [2, 2, 1, 2, 2]  # varied (a row a world) but the rest lengths
    assert comp.staged_size == sum(a.shape[-1] * (3 if a.dtype == wp.vec3f else 1) for a in tables) == 3 + 3 + 3 + 3 + 1
    assert v.t0_slots.shape[0] > batch_module.STAGE_MAX_ELEMENTS


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("staged", [True, False])
def test_staged_or_not_the_shared_form_gives_the_solo_bits(precision, staged, monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    if not staged:
        monkeypatch.setattr(batch_module, "STAGE_MAX_ELEMENTS", 0)
    batch = pd.Batch(scene(), 2, VARY, device=DEVICE, precision=precision, shared_state=True)
    assert (batch.shards[0].comp.staged_size > 0) is staged
    batch.run("symplectic-euler", 1e-4, 3)
    for i in range(2):
        b, _ = batch.world_builder(i)
        s = b.build(device=DEVICE, precision=precision)
        s.check_stability = False
        s.run(pd.SymplecticEuler(), 1e-4, 3)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
def test_the_sm90_staged_walk_reads_its_tables_from_shared_memory(monkeypatch, tmp_path):
    from test_batch_shared import _float_ops

    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    b = cloth_scene(8)
    ptx = {}
    for staged in (True, False):
        if not staged:
            monkeypatch.setattr(batch_module, "STAGE_MAX_ELEMENTS", 0)
        shard = batch_module.Shard(b, batch_module.parse_vary({"stiffness_scale": np.array([0.8, 1.2])}, 2, b), 2,
                                   device=DEVICE)
        ev = bk.BatchEvaluation(shard.comp, shard.precision, cpu=False, vary_mass=False, vary_dt=False)
        kernel = bk.make_symplectic_euler_step(ev, 0, shard.particle_count, 32)
        kernel.module.options["block_dim"] = 32
        wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path / str(staged), use_ptx=True)
        ptx[staged] = "".join(p.read_text() for p in (tmp_path / str(staged)).rglob("*.ptx"))
    count = {k: (len(re.findall(r"ld\.global(?:\.nc)?\.f32", t)), len(re.findall(r"ld\.shared\.f32", t)))
             for k, t in ptx.items()}
    # a slot group's ks, kd and rest (3 x 4 loads) and gravity's g (3) from shared memory instead of global memory,
    # less the staging's own loads (a thread's element of ks, kd, rest and g's components)
    assert count[False][0] - count[True][0] >= 3 * 4 + 3 - (3 + 3), count
    assert count[True][1] - count[False][1] >= 3 * 4, count  # (g's a vector load)
    ops = _float_ops(ptx[False], "f32")
    assert len(ops) > 100 and _float_ops(ptx[True], "f32") == ops


def test_the_tables_past_the_budget_are_read_in_place_with_the_same_bits(monkeypatch):
    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    monkeypatch.setattr(batch_module, "STAGE_MAX_SCALARS", 3 + 3 + 1)  # ks's row and kd's, then drag's k
    batch = pd.Batch(scene(), 2, VARY, device=DEVICE, shared_state=True)
    comp = batch.shards[0].comp
    call = comp.source[comp.source.index("def particle_force_staged"):]
    assert "T.t0_ks, T.t0_kd, F.t0_rest" in call and "term1(F.t1_g[w]," in call and "term2(T.t2_k," in call
    assert comp.staged_size == 3 + 3 + 1
    batch.run("symplectic-euler", 1e-4, 3)
    for i in range(2):
        b, _ = batch.world_builder(i)
        s = b.build(device=DEVICE)
        s.check_stability = False
        s.run(pd.SymplecticEuler(), 1e-4, 3)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
