"""The chooser's cost of the multigrid-preconditioned solve (particledyn/scenes: multigrid_cost,
implicit_cost) follows the near-null modes its hierarchy takes on the system's device and precision:
the rigid-body modes' flat ~20 iterations, translations' growing with the cloth's side."""

import types

import pytest

from particledyn import scenes
from particledyn.precision import resolve_precision
from particledyn.solvers import multigrid as mgmod

F32, F64 = resolve_precision("float32"), resolve_precision("float64")


def _stand_in(side, cuda, precision=F32):
    """What the cost reads of a system: its particle count, device and precision."""
    return types.SimpleNamespace(particle_count=side * side, device=types.SimpleNamespace(is_cuda=cuda),
                                 precision=precision)


def test_rigid_modes_cost_a_flat_twenty_iterations():
    for side in (256, 1024, 2048):
        for cuda in (False, True):  # (on CUDA in float32 "auto" refreshes them in float64: rigid there too)
            near_null, iterations, each = scenes.multigrid_cost(_stand_in(side, cuda))
            assert near_null == "rigid" and iterations == scenes.MULTIGRID_CG_ITERATIONS
            assert each == scenes.MULTIGRID_EVALUATIONS_PER_ITERATION


def test_translations_cost_grows_with_the_side(monkeypatch):
    # float32 products on CUDA: "auto" takes translations, whose iterations were measured to grow
    monkeypatch.setitem(mgmod.OPTIONS, "coarse_precision", "same")
    got = {side: scenes.multigrid_cost(_stand_in(side, True)) for side in (128, 256, 512, 1024)}
    assert {g[0] for g in got.values()} == {"translations"}
    assert got[128][1] == got[256][1] == scenes.MULTIGRID_CG_ITERATIONS
    assert got[512][1] == pytest.approx(37, abs=3) and got[1024][1] == pytest.approx(70, abs=5)  # measured ~36, ~70
    assert got[1024][2] < scenes.MULTIGRID_EVALUATIONS_PER_ITERATION  # (3x3 coarse blocks: cheaper iterations)
    # ... but not on the CPU, nor in float64 (rigid there)
    assert scenes.multigrid_cost(_stand_in(1024, False))[0] == "rigid"
    assert scenes.multigrid_cost(_stand_in(1024, True, F64))[0] == "rigid"
    monkeypatch.setitem(mgmod.OPTIONS, "near_null", "translations")  # asked for: taken everywhere
    assert scenes.multigrid_cost(_stand_in(1024, False))[1] == got[1024][1]


def test_the_choice_names_the_modes_and_their_iterations():
    scene = scenes.get_scene("hanging-cloth")
    system = scene.builder(size=72).build(device="cpu")  # (past the multigrid's 4,096 particles)
    choice = scenes.choose(scene, system)
    if choice.preconditioner != "multigrid":
        pytest.skip("the chooser keeps the scene's solver at this size")
    assert "multigrid of the rigid-body modes" in choice.reason and "about 20 iterations a step" in choice.reason
    assert choice.iterations == scenes.MULTIGRID_CG_ITERATIONS
