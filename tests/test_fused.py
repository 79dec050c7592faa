"""particledyn.fused: a term's register cap (``Term.max_registers``) reaches the fused kernels alone.

Oracles: the kernel options Warp compiles with (``cuda_max_registers``, applied on CUDA, ignored on the
CPU); a capped and an uncapped system of the same scene, which must not share generated code (Warp
shares compiled modules, and their options, between kernels of the same code) yet step to the same bits.
"""

import numpy as np

import particledyn as pd


def scene(cap: int):
    b = pd.Builder()
    b.add_cloth_grid(6, 6, 0.05, origin=(-0.125, 0.283, -0.125), mass=0.01, stiffness=50.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    b.add_sphere((0.0, 0.0, 0.0), 0.28, restitution=0.2, friction=0.3)
    b._colliders[-1]._max_registers = cap
    return b.build(device="cpu", precision="float32")


def test_a_register_cap_reaches_only_its_own_fused_kernels_and_keeps_the_bits():
    solver = pd.SymplecticEuler()
    plain, capped = scene(0), scene(48)
    plain.run(solver, 1e-3, 60)
    capped.run(solver, 1e-3, 60)
    k_plain = plain.stepper(solver, 1e-3)._step.kernel
    k_capped = capped.stepper(solver, 1e-3)._step.kernel
    assert plain.stepper(solver, 1e-3).comp.max_registers == 0
    assert capped.stepper(solver, 1e-3).comp.max_registers == 48
    assert k_capped.options.get("cuda_max_registers") == 48
    assert "cuda_max_registers" not in k_plain.options
    assert k_plain is not k_capped and k_plain.module is not k_capped.module
    assert np.abs(np.linalg.norm(capped.positions(), axis=1) - 0.28).min() < 1e-4  # it lies on the sphere
    np.testing.assert_array_equal(plain.positions(), capped.positions())
    np.testing.assert_array_equal(plain.velocities(), capped.velocities())
