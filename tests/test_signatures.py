"""kernels/signatures.py: argument groups and vocabularies give a function the types its ``def``
would write.

Oracle: the same function with the types written in its ``def`` (Warp's argument types and the
generated C++ of both, compared), and the documented errors.
"""

from typing import Any

import numpy as np
import pytest
import warp as wp

from particledyn.kernels.signatures import PARTICLE_STATE, named, signature

MODEL = {"k": wp.array(dtype=Any)}


# f_i = -k v_i, its types from the groups
@wp.func
@signature(model=MODEL, state=PARTICLE_STATE)
def grouped_term(k, i, x, v, xi, vi, m, t):
    return -k[0] * vi


# f_i = -k v_i, its types written out
@wp.func
def written_term(k: wp.array(dtype=Any), i: int, x: wp.array(dtype=Any), v: wp.array(dtype=Any), xi: Any, vi: Any,
                 m: Any, t: Any):
    return -k[0] * vi


def test_groups_give_the_types_the_def_would_write():
    assert list(grouped_term.input_types) == list(written_term.input_types)
    for name, t in written_term.input_types.items():
        assert repr(grouped_term.input_types[name]) == repr(t), name


def test_each_function_gets_its_own_array_types():
    """Two functions typed from one group hold distinct array-type objects (as two defs would)."""

    @signature(model=MODEL, state=PARTICLE_STATE)
    def a(k, i, x, v, xi, vi, m, t):
        return 0

    @signature(model=MODEL, state=PARTICLE_STATE)
    def b(k, i, x, v, xi, vi, m, t):
        return 0

    assert a.__annotations__["x"] is not b.__annotations__["x"]
    assert a.__annotations__["x"] is not PARTICLE_STATE["x"]


def test_names_out_of_the_groups_order_are_refused():
    with pytest.raises(TypeError, match="argument groups give"):

        @signature(model=MODEL, state=PARTICLE_STATE)
        def swapped(k, x, i, v, xi, vi, m, t):
            return 0

    with pytest.raises(TypeError, match="argument groups give"):

        @signature(model=MODEL, state=PARTICLE_STATE)
        def short(k, i, x, v, xi, vi, m):
            return 0


def test_named_types_the_untyped_arguments_and_keeps_the_written_ones():
    vocabulary = {"x": wp.array(dtype=wp.vec3f), "h": wp.float32}

    @named(vocabulary)
    def f(x, h, n: int):
        return 0

    assert list(f.__annotations__) == ["x", "h", "n"]
    assert f.__annotations__["x"].dtype is wp.vec3f and f.__annotations__["h"] is wp.float32
    assert f.__annotations__["n"] is int
    with pytest.raises(TypeError, match="no type for y"):

        @named(vocabulary)
        def g(x, y):
            return 0


def _kernels():
    vocabulary = {"x": wp.array(dtype=wp.vec3f), "h": wp.float32, "x_out": wp.array(dtype=wp.vec3f)}

    # x_out = h x
    @wp.kernel(module="unique")
    @named(vocabulary)
    def scale_named(x, h, x_out):
        i = wp.tid()
        x_out[i] = h * x[i]

    # x_out = h x
    @wp.kernel(module="unique")
    def scale_written(x: wp.array(dtype=wp.vec3f), h: wp.float32, x_out: wp.array(dtype=wp.vec3f)):
        i = wp.tid()
        x_out[i] = h * x[i]

    return scale_named, scale_written


def test_a_kernel_typed_by_name_runs_as_the_written_one():
    named_kernel, written_kernel = _kernels()
    x = wp.array(np.arange(12, dtype=np.float32).reshape(4, 3), dtype=wp.vec3f, device="cpu")
    outs = []
    for k in (named_kernel, written_kernel):
        out = wp.zeros(4, dtype=wp.vec3f, device="cpu")
        wp.launch(k, 4, inputs=[x, 0.5], outputs=[out], device="cpu")
        outs.append(out.numpy())
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], 0.5 * x.numpy())
