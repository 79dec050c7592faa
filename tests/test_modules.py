"""Which Warp module each generated kernel goes to (kernels/modules.py).

Oracles: the kernels' own module objects (a fast path's kernels share one module, named after its
content, loaded once), Warp's CUDA code generation (per-kernel options on each kernel's entry point,
without a GPU), and the reference path (the grouped kernels still give its bits).
"""

from typing import Any

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.kernels import fused, modules
from particledyn.kernels import system as system_kernels

DT = 2.0e-3


# f = -0.01 v + (0, 0, 0.02 sin 3t)   (a field of this file's own: generated code no other file makes)
@wp.func
def stir(x: Any, v: Any, t: Any):
    return type(t)(-0.01) * v + type(x)(type(t)(0.0), type(t)(0.0), type(t)(0.02) * wp.sin(type(t)(3.0) * t))


STIR = pd.Field(stir)


# x_i = -x_i   (a generic kernel with an option of its own)
@wp.kernel(enable_backward=False, module="unique")
def negate(x: wp.array(dtype=Any)):
    i = wp.tid()
    x[i] = -x[i]


def scene(precision="float32"):
    """A 3 x 3 cloth, nailed at a corner, under gravity and the stir field, above a plane."""
    b = pd.Builder()
    g = b.add_cloth_grid(3, 3, 0.05, origin=(-0.05, 0.3, 0.0), mass=0.01, stiffness=80.0, damping=0.02)
    b.nail(g[0, 0])
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_force(STIR)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), restitution=0.3, friction=0.2)
    system = b.build(device="cpu", precision=precision)
    system.check_stability = False
    return system


def step_kernels(stepper) -> list:
    """The kernels of a stepper's fused step (and its scatter pass)."""
    step = stepper._step
    found = [stepper._scatter] if stepper._scatter is not None else []
    for value in vars(step).values():
        for k in value if isinstance(value, (list, tuple)) else (value,):
            if isinstance(k, wp.Kernel) and k not in found:
                found.append(k)
    return found


@pytest.mark.parametrize("name, count", [("rk4", 5), ("verlet", 3), ("symplectic-euler", 2)])
def test_a_fused_step_is_one_module_per_scene_and_solver_and_gives_the_reference_bits(name, count):
    fast, ref = scene(), scene()
    solver = pd.SOLVERS[name]()
    fast.run(solver, DT, 6)
    stepper = fast.stepper(solver, DT)
    kernels = step_kernels(stepper)
    # the CPU's scatter pass and every stage kernel, in the one module, named after its content
    assert len(kernels) == count
    (module,) = {k.module for k in kernels}
    assert isinstance(module, modules.GroupModule) and module.sealed
    assert module.name.startswith("step_") and len(module.execs) == 1
    assert {k: v for k, v in module.options.items() if k in fused.KERNEL_OPTIONS} == fused.KERNEL_OPTIONS
    # the same module (no recompile) for a second scene with the same generated code
    other = scene()
    other.run(solver, DT, 2)
    assert {k.module for k in step_kernels(other.stepper(solver, DT))} == {module}
    assert len(module.execs) == 1
    for _ in range(6):
        solver.step(ref, DT)
    assert fast.positions().tobytes() == ref.positions().tobytes()
    assert fast.velocities().tobytes() == ref.velocities().tobytes()


def make_scaled(scale: float):
    """A toy factory: y_i = scale x_i (its kernels share a function name)."""

    # y_i = scale x_i
    @modules.factory_kernel()
    def scaled(x: wp.array(dtype=wp.float32), y: wp.array(dtype=wp.float32)):
        i = wp.tid()
        y[i] = wp.float32(scale) * x[i]

    return scaled


def test_a_group_never_takes_a_kernel_after_its_module_loaded():
    x = wp.array(np.arange(4, dtype=np.float32), device="cpu")
    y = wp.zeros_like(x)
    with modules.one_module("test_modules_toy", "sealing"):
        first = modules.made_once("half", lambda: make_scaled(0.5))
    wp.launch(first, dim=4, inputs=[x], outputs=[y], device="cpu")
    loaded = first.module.execs[(None, 1)]
    with modules.one_module("test_modules_toy", "sealing"):
        again = modules.made_once("half", lambda: make_scaled(0.5))
        second = modules.made_once("twice", lambda: make_scaled(2.0))
    assert again is first  # made once per group
    assert second.module is not first.module  # a new module: the loaded one keeps its hash
    wp.launch(second, dim=4, inputs=[x], outputs=[y], device="cpu")
    wp.launch(first, dim=4, inputs=[x], outputs=[y], device="cpu")
    assert first.module.execs[(None, 1)] is loaded
    np.testing.assert_array_equal(y.numpy(), 0.5 * np.arange(4))
    # outside a group a factory's kernel has a module of its own
    alone = make_scaled(3.0)
    assert not isinstance(alone.module, modules.GroupModule)


def test_a_factorys_kernels_in_one_module_replay_in_a_cpu_graph_as_they_run():
    # Warp's CPU graphs find a kernel by its name and its module: the group names them apart
    with modules.one_module("test_modules_toy", "graph"):
        a, b, c = (modules.made_once(s, lambda s=s: make_scaled(s)) for s in (0.5, 2.0, -3.0))
    assert a.module is b.module is c.module and len({a.key, b.key, c.key}) == 3
    x = wp.array(np.arange(1, 5, dtype=np.float32), device="cpu")
    y, z = wp.zeros_like(x), wp.zeros_like(x)
    launches = [wp.launch(k, dim=4, inputs=[src], outputs=[dst], device="cpu", record_cmd=True)
                for k, src, dst in ((a, x, y), (b, y, z), (c, z, y))]
    with wp.ScopedCapture(device="cpu", force_module_load=False) as capture:
        for launch in launches:
            launch.launch()
    y.zero_()
    wp.capture_launch(capture.graph)
    np.testing.assert_array_equal(y.numpy(), -3.0 * 2.0 * 0.5 * np.arange(1, 5))


def test_per_kernel_cuda_options_stay_on_their_own_kernels_in_a_shared_module():
    from warp._src.context import ModuleBuilder

    def make(bounds, registers):
        # y_i = x_i + 1
        @modules.factory_kernel(launch_bounds=bounds, cuda_max_registers=registers)
        def shifted(x: wp.array(dtype=wp.float32), y: wp.array(dtype=wp.float32)):
            i = wp.tid()
            y[i] = x[i] + wp.float32(1.0)

        return shifted

    with modules.one_module("test_modules_toy", "options"):
        bounded = modules.made_once("bounded", lambda: make((256, 5), None))
        capped = modules.made_once("capped", lambda: make(None, 72))
        plain = modules.made_once("plain", lambda: make(None, None))
    module = bounded.module
    assert capped.module is module and plain.module is module
    assert bounded.options["launch_bounds"] == (256, 5) and capped.options["cuda_max_registers"] == 72
    options = module.resolve_options(wp.config) | {"output_arch": 90}
    source = ModuleBuilder(module, options, target="cuda").codegen("cuda")
    entries = [line for line in source.splitlines() if "__global__" in line and "_cuda_kernel_forward" in line]
    assert len(entries) == 3
    assert sum("__launch_bounds__(256, 5)" in line for line in entries) == 1
    assert sum("MAXNREG(72)" in line for line in entries) == 1
    assert sum("__launch_bounds__" not in line and "MAXNREG" not in line for line in entries) == 1


def test_a_files_generic_kernel_runs_through_one_copy_per_argument_types():
    k = system_kernels.clear_forces
    copies = {}
    for precision in ("float32", "float64"):
        vec3 = wp.vec3f if precision == "float32" else wp.vec3d
        f = wp.ones(5, dtype=vec3, device="cpu")
        modules.typed_launch(k, dim=5, outputs=[f], device="cpu")
        assert not f.numpy().any()
        copies[precision] = modules.typed(k, [f])
    a, b = copies.values()
    assert a is not b and a.module is not b.module and k.module not in (a.module, b.module)
    assert a is modules.typed(k, [wp.zeros(1, dtype=wp.vec3f, device="cpu")])  # found again
    x = wp.array([1.0, -2.0], dtype=wp.float64, device="cpu")
    modules.typed_launch(negate, dim=2, inputs=[x], device="cpu")
    np.testing.assert_array_equal(x.numpy(), [-1.0, 2.0])
    assert modules.typed(negate, [x]).options["enable_backward"] is False  # the kernel's options kept
    assert modules.typed(fused.set_time, []) is fused.set_time  # not generic: itself
