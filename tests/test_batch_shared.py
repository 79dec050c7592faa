"""The batched symplectic step's shared-memory form (``pd.Batch(shared_state=True)``: one block a world,
the world's x and v loaded into shared tiles and read there): world i against the same scene run alone
(the oracle), bit for bit, forced on the CPU (a block is one thread there) with the CPU's scatter and
with the GPU's ELL gather (whose neighbour reads then come from the tiles); the watchdog; the automatic
choice; and, where CUDA compiles, the sm_90 code: neighbour reads from shared memory, the same
floating-point operations in the same order as the per-particle form."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels import batch as bk

from test_batch import W, cloth, materials, solo

DEVICE = "cpu"


def check_worlds(batch, solver, dt, runs, precision):
    for i in range(batch.world_count):
        s = solo(batch, i, solver, dt, runs, precision, device=DEVICE)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
        np.testing.assert_array_equal(batch.velocities(i), s.velocities())
        assert batch.times()[i] == s.time


# (the CPU's scatter in float32; the GPU's gather, whose neighbour reads are the tiles', in both precisions)
@pytest.mark.parametrize("precision, layout", [("float32", "scatter"), ("float32", "gather"), ("float64", "gather")])
def test_the_shared_form_gives_the_solo_bits(precision, layout, monkeypatch):
    if layout == "gather":  # the GPU's ELL walk on the CPU: every neighbour read from the tiles
        monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    batch = pd.Batch(cloth(), W, materials(), device=DEVICE, precision=precision, shared_state=True)
    assert all(s.shared_state for s in batch.shards)
    batch.run("symplectic-euler", 2e-3, 70)  # a 64-step graph, then single steps
    batch.run("symplectic-euler", 2e-3, 25)
    assert batch.blown_up().size == 0 and (batch.step_counts() == 95).all()
    check_worlds(batch, "symplectic-euler", 2e-3, (70, 25), precision)
    assert not np.array_equal(batch.positions(0), batch.positions(1))


def test_a_world_that_blows_up_in_the_shared_form_is_frozen_as_alone():
    b = cloth(plane=False, drag=False)
    v0 = np.zeros((W, b.particle_count, 3))
    v0[0, :, 1], v0[2, :, 0] = 0.5, -0.3
    batch = pd.Batch(b, W, {"dt": np.array([1e-3, 0.05, 2e-3]), "v0": v0}, device=DEVICE, shared_state=True)
    batch.run("symplectic-euler", None, 150)
    np.testing.assert_array_equal(batch.blown_up(), [1])
    for i in (0, 2):  # the neighbours went on
        s = solo(batch, i, "symplectic-euler", None, (150,), device=DEVICE)
        np.testing.assert_array_equal(batch.positions(i), s.positions())
    b1, dt1 = batch.world_builder(1)
    s = b1.build(device=DEVICE)
    s.check_stability = False
    with pytest.raises(pd.InstabilityError) as alone:
        s.run(pd.SymplecticEuler(), dt1, 150)
    np.testing.assert_array_equal(batch.positions(1), s.positions())
    np.testing.assert_array_equal(batch.velocities(1), s.velocities())
    err = batch.failure(1)
    assert (err.step, err.time, err.particle) == (alone.value.step, alone.value.time, alone.value.particle)


def test_the_form_is_chosen_by_the_state_that_fits():
    from particledyn.precision import resolve_precision

    f32, f64 = resolve_precision("float32"), resolve_precision("float64")
    # 2 vec3 a particle within 48 KiB: 2,048 particles in float32, 1,024 in float64, on CUDA only
    assert bk.shared_state_fits(2048, f32, cpu=False) and not bk.shared_state_fits(2049, f32, cpu=False)
    assert bk.shared_state_fits(1024, f64, cpu=False) and not bk.shared_state_fits(1025, f64, cpu=False)
    assert not bk.shared_state_fits(12, f32, cpu=True)
    # and the worlds give every SM SHARED_MIN_WORLDS_PER_SM blocks (a block a world)

    class Card:
        is_cpu, sm_count = False, 132

    need = bk.SHARED_MIN_WORLDS_PER_SM * 132
    assert bk.shared_state_default(1024, need, f32, Card) and not bk.shared_state_default(1024, need - 1, f32, Card)
    assert not bk.shared_state_default(4096, need, f32, Card)
    assert not pd.Batch(cloth(), 2, device=DEVICE).shards[0].shared_state
    assert pd.Batch(cloth(), 2, device=DEVICE, shared_state=True).shards[0].shared_state
    # a block a world: a quarter of the world's particles (four a thread) in whole warps, at most SHARED_BLOCK_DIM;
    # one on the CPU
    assert bk.shared_block_dim(12, cpu=False) == 32 and bk.shared_block_dim(256, cpu=False) == 64
    assert bk.shared_block_dim(129, cpu=False) == 64 and bk.shared_block_dim(512, cpu=False) == 128
    assert bk.shared_block_dim(1024, cpu=False) == bk.SHARED_BLOCK_DIM and bk.shared_block_dim(1024, cpu=True) == 1


def _float_ops(ptx: str, suffix: str) -> list:
    body = ptx[ptx.index(".entry"):]
    return re.findall(r"^\s*((?:add|sub|mul|fma|div|sqrt|rcp|neg|abs|max|min|setp\.[a-z]+)\.[a-z.]*" + suffix + r")\b",
                      body, re.M)


@pytest.mark.cuda
@pytest.mark.skipif(not (wp.is_cuda_available() or os.environ.get("PD_CUDA_COMPILE") == "1"),
                    reason="no CUDA device (PD_CUDA_COMPILE=1 compiles with NVRTC alone)")
@pytest.mark.parametrize("block", [32, 64])  # a thread advancing two particles; a thread a particle
def test_the_sm90_shared_form_reads_shared_memory_with_the_same_arithmetic(block, monkeypatch, tmp_path):
    from particledyn import batch as batch_module
    from particledyn.bench import cloth_scene

    monkeypatch.setitem(pd.Springs.layouts, "cpu", pd.Springs.layouts["cuda"])
    b = cloth_scene(8)
    shard = batch_module.Shard(b, batch_module.parse_vary({"stiffness_scale": np.array([0.8, 1.2])}, 2, b), 2,
                               device=DEVICE)
    ev = bk.BatchEvaluation(shard.comp, shard.precision, cpu=False, vary_mass=False, vary_dt=False)
    ptx = {}
    for form, kernel in (("particle", bk.make_symplectic_euler_step(ev)),
                         ("shared", bk.make_symplectic_euler_step(ev, 0, shard.particle_count, block))):
        kernel.module.options["block_dim"] = block
        wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path / form, use_ptx=True)
        ptx[form] = "".join(p.read_text() for p in (tmp_path / form).rglob("*.ptx"))
    assert "ld.shared" not in ptx["particle"]
    assert len(re.findall(r"ld\.shared\.f32", ptx["shared"])) >= 6 * 4  # a slot group's x_j, v_j at least
    ops = _float_ops(ptx["particle"], "f32")
    assert len(ops) > 100 and _float_ops(ptx["shared"], "f32") == ops


@pytest.mark.cuda
@pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("precision", ["float32", "float64"])
# rows of 25 vec3 (copied element by element), of 64 (16 bytes at a time), of 1,024 (4 particles a thread; in
# float64 48 KiB of shared memory, past the default 48 KiB with Warp's slots: the opt-in)
@pytest.mark.parametrize("size", [5, 8, 32])
def test_cuda_both_forms_give_the_solo_bits(size, precision):
    from particledyn.bench import cloth_scene

    b = cloth_scene(size)
    b.add_force(pd.Drag(0.01))
    vary = {"stiffness_scale": np.array([0.5, 1.0, 2.0]), "mass_scale": np.array([1.0, 1.5, 0.8])}
    for shared in (True, False):
        batch = pd.Batch(b, 3, vary, device="cuda:0", precision=precision, shared_state=shared)
        assert batch.shards[0].shared_state is shared
        batch.run("symplectic-euler", 1e-4, 66)  # a 64-step graph, then single steps
        assert batch.blown_up().size == 0
        for i in range(3):
            bi, _ = batch.world_builder(i)
            s = bi.build(device="cuda:0", precision=precision)
            s.check_stability = False
            s.run(pd.SymplecticEuler(), 1e-4, 66)
            np.testing.assert_array_equal(batch.positions(i), s.positions())
            np.testing.assert_array_equal(batch.velocities(i), s.velocities())
