"""particledyn.fused: a term's register cap (``Term.max_registers``) reaches the fused kernels alone;
generated code is named by its content, the same in every process.

Oracles: the kernel options Warp compiles with (``cuda_max_registers``, applied on CUDA, ignored on the
CPU); a capped and an uncapped system of the same scene, which must not share generated code (Warp
shares compiled modules, and their options, between kernels of the same code) yet step to the same bits;
two separately made structs of the same fields (what a new process makes), which must give one name.
"""

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.fused import content_digest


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


def test_the_cap_goes_on_the_kernels_that_respond_alone():
    # Verlet: its end kernel responds, its begin kernel does not (a cap there makes ptxas use more registers)
    solver = pd.Verlet()
    step = scene(48).stepper(solver, 1e-3)._step  # (the kernels made, not compiled)
    assert step.end.options.get("cuda_max_registers") == 48
    assert "cuda_max_registers" not in step.begin.options


def test_a_closed_mesh_caps_its_responding_kernels_at_80_registers_and_an_open_one_does_not():
    from particledyn.shapes import CLOSED_MESH_MAX_REGISTERS

    # a regular octahedron (closed: every edge shared by two faces wound opposite ways), then without a face
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) * 0.3
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    caps = []
    for faces in (f, f[1:]):
        b = pd.Builder()
        b.add_cloth_grid(4, 4, 0.05, origin=(-0.075, 0.35, -0.075), mass=0.01, stiffness=50.0)
        b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
        b.add_mesh_collider(v, faces, friction=0.3)
        system = b.build(device="cpu", precision="float32")
        caps.append(system.stepper(pd.SymplecticEuler(), 1e-3)._step.kernel.options.get("cuda_max_registers"))
    assert CLOSED_MESH_MAX_REGISTERS == 80
    assert caps == [80, None]



def _params(dtype):
    """A new struct each call, as a shape's parameters are made anew in every process."""
    class Params:
        center: dtype
        radius: float

    return wp.struct(Params)


def test_generated_code_is_named_by_its_structs_fields_not_their_addresses():
    # (the fused code of a scene with a shape: its parameter struct's repr holds its address, so a name
    # from it was another in every process, and Warp's kernel cache on disk never found the code again)
    source = "@wp.func\ndef f(s: T0, x: vec3):\n    return x\n"
    types = {"vec3": wp.vec3f, "scalar": wp.float32}
    one, two = _params(wp.vec3f), _params(wp.vec3f)
    assert one is not two and repr(one) != repr(two)
    assert content_digest(source, {}, {**types, "T0": one}) == content_digest(source, {}, {**types, "T0": two})
    assert content_digest(source, {}, {**types, "T0": one}) != content_digest(source, {}, {**types, "T0": _params(wp.vec3d)})
    assert content_digest(source, {}, {**types, "T0": one}) != content_digest(source + "\n", {}, {**types, "T0": one})

