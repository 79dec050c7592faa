"""The multigrid's near-null space by device and precision: "auto" keeps the rigid-body modes, except
on CUDA in float32 with the refresh's products in float32 (coarse_precision "same"), where their CG
was seen to stall: translations there."""

import types

import warp as wp

from particledyn.precision import resolve_precision
from particledyn.scenes import get_scene
from particledyn.solvers.multigrid import Multigrid, auto_near_null


def test_auto_near_null_by_device_and_precision():
    cpu, cuda = wp.get_device("cpu"), types.SimpleNamespace(is_cuda=True)
    assert auto_near_null(cpu, resolve_precision("float32")) == "rigid"
    assert auto_near_null(cpu, resolve_precision("float64")) == "rigid"
    assert auto_near_null(cuda, resolve_precision("float32")) == "rigid"  # (its products then in float64)
    assert auto_near_null(cuda, resolve_precision("float32"), "same") == "translations"
    assert auto_near_null(cuda, resolve_precision("float32"), "products") == "rigid"
    assert auto_near_null(cuda, resolve_precision("float64")) == "rigid"
    assert auto_near_null(cuda, resolve_precision("float64"), "same") == "rigid"


def test_the_default_hierarchy_on_the_cpu_carries_the_rigid_modes():
    system = get_scene("hanging-cloth").builder(size=16).build(device="cpu", precision="float32")
    state = system.get_state()
    h = 100.0 / system.omega_max()
    mg = Multigrid(system.system_matrix(state, -h * h, -h), system.free, system.views(state)[0])
    assert mg.rigid and mg.block_sizes[1] == 6
