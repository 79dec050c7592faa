"""kernels/modules.overload: a generic kernel's overload, found once per kind of arguments, is the one
Warp itself infers for them, so no two kinds of argument share a cached overload.

Oracle: NumPy on the same inputs; each launch's result depends on the kind of its arguments (an
indexed array's indices, an int or float scalar, a struct's fields), so a launch run through another
kind's overload fails the comparison (or Warp's own argument check); each cached overload's argument
types are those Warp infers for the arguments (a 2-D array of a 1-D one's dtype included).
"""

from typing import Any

import numpy as np
import warp as wp

from particledyn.kernels import modules


@wp.struct
class Half:
    w: wp.float32


@wp.struct
class Double:
    w: wp.float32
    u: wp.float32


# y = a[i]: one entry of a 1-D array
@wp.func
def entry(a: wp.array(dtype=wp.float32), i: int):
    return wp.float64(a[i])


# y = a[i]: one entry of an indexed array
@wp.func
def entry(a: wp.indexedarray(dtype=wp.float32), i: int):
    return wp.float64(a[i])


# y = a[i]: one entry of a float64 array
@wp.func
def entry(a: wp.array(dtype=wp.float64), i: int):
    return a[i]


# y = s (a scalar's value as float64)
@wp.func
def value(s: wp.int32):
    return wp.float64(s)


# y = s
@wp.func
def value(s: wp.float32):
    return wp.float64(s)


# y = s.w / 2
@wp.func
def value(s: Half):
    return wp.float64(s.w) * wp.float64(0.5)


# y = s.w + 100 s.u
@wp.func
def value(s: Double):
    return wp.float64(s.w) + wp.float64(100.0) * wp.float64(s.u)


# out_i = entry(a, i) + value(s)
@wp.kernel
def probe(
    # State in:
    a: Any,
    s: Any,
    # out:
    out: wp.array(dtype=wp.float64),
):
    i = wp.tid()
    out[i] = entry(a, i) + value(s)


def _launch(a, s, n=3):
    out = wp.zeros(n, dtype=wp.float64, device="cpu")
    modules.typed_launch(probe, dim=n, inputs=[a, s], outputs=[out], device="cpu")
    return out.numpy()


def test_each_kind_of_argument_runs_its_own_overload():
    base = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], dtype=np.float32)
    flat = wp.array(base[:3], dtype=wp.float32, device="cpu")
    grid = wp.array(base.reshape(3, 2), dtype=wp.float32, device="cpu")
    whole = wp.array(base, dtype=wp.float32, device="cpu")
    indexed = wp.indexedarray(whole, [wp.array([5, 0, 3], dtype=wp.int32, device="cpu")])
    wide = wp.array(base[:3], dtype=wp.float64, device="cpu")
    half, double = Half(), Double()
    half.w, double.w, double.u = 3.0, 3.0, 0.25
    cases = [  # (array, scalar, NumPy's answer), each kind launched twice, in an interleaved order
        (flat, 2, base[:3] + 2.0),
        (flat, 2.5, base[:3] + 2.5),
        (indexed, 2.5, base[[5, 0, 3]] + 2.5),
        (wide, 2.5, base[:3].astype(np.float64) + 2.5),
        (flat, half, base[:3] + 1.5),
        (flat, double, base[:3] + 28.0),
    ]
    for _ in range(2):
        for a, s, want in cases:
            np.testing.assert_array_equal(_launch(a, s), want)
    out = wp.zeros(1, dtype=wp.float64, device="cpu")
    kinds = [(a, s) for a, s, _ in cases] + [(grid, 2.5)]  # a 2-D array of the 1-D one's dtype too
    found = [modules.overload(probe, [a, s, out]) for a, s in kinds]
    assert len({id(k) for k in found}) == len(kinds)  # no two kinds share an overload
    for k, (a, s) in zip(found, kinds):  # each one is the overload Warp infers for its arguments
        want = modules.typed(probe, [a, s, out]).infer_argument_types([a, s, out])
        assert all(wp.types.types_equal(g, w) for g, w in zip(k.adj.arg_types.values(), want))
        assert k.adj.arg_types["a"].ndim == a.ndim
