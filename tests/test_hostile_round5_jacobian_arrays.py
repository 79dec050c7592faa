"""Hostile round 5: ``system.jacobian_product`` / ``jacobian_diagonal`` with arrays of the wrong
length: a short ``p`` was read beyond its end (garbage in the product, in silence), a short ``out``
written beyond its end (the heap corrupted: ``free(): invalid next size``, the process killed).
Both run in a child process, so a regression cannot take the test run down."""

import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent("""
    import sys
    import numpy as np, warp as wp
    import particledyn as pd
    wp.config.quiet = True
    b = pd.Builder()
    b.add_cloth_grid(4, 4, 0.1, mass=0.01, stiffness=500.0, damping=0.01)
    s = b.build(device="cpu")
    n, y = s.particle_count, s.get_state()
    case = sys.argv[1]
    good = wp.ones(n, dtype=wp.vec3)
    arrays = {"p": wp.ones(2, dtype=wp.vec3), "out": wp.zeros(2, dtype=wp.vec3),
              "p64": wp.ones(n, dtype=wp.vec3d), "pnumpy": np.ones((n, 3)), "diag": wp.zeros(2, dtype=wp.mat33)}
    try:
        if case == "p":
            s.jacobian_product(y, arrays["p"], -1e-4, -1e-2, wp.zeros(n, dtype=wp.vec3))
        elif case == "out":
            s.jacobian_product(y, good, -1e-4, -1e-2, arrays["out"])
        elif case in ("p64", "pnumpy"):
            s.jacobian_product(y, arrays[case], -1e-4, -1e-2, wp.zeros(n, dtype=wp.vec3))
        else:
            s.jacobian_diagonal(y, -1e-4, -1e-2, arrays["diag"])
    except pd.SceneError as e:
        print("SceneError:", e)
        sys.exit(0)
    print("no error")
    sys.exit(1)
""")


@pytest.mark.parametrize("case, words", [
    ("p", "jacobian_product: p: expected a Warp array of vec3f, shape [16]"),
    ("out", "jacobian_product: out: expected a Warp array of vec3f, shape [16]"),
    ("p64", "got vec3d[16]"),
    ("pnumpy", "got ndarray"),
    ("diag", "jacobian_diagonal: out: expected a Warp array of mat33f, shape [16]"),
])
def test_wrong_arrays_are_refused(case, words):
    got = subprocess.run([sys.executable, "-c", CHILD, case], capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, (got.returncode, got.stdout, got.stderr[-2000:])
    assert words in got.stdout


def test_the_right_arrays_give_the_product():
    import numpy as np
    import warp as wp

    import particledyn as pd

    b = pd.Builder()
    b.add_particles(np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.zeros((2, 3)), np.ones(2))
    b.add_springs([0], [1], [10.0], [0.0], [1.0])  # at rest: df/dx = -k (e e^T) on the pair
    s = b.build(device="cpu")
    out = wp.zeros(2, dtype=wp.vec3)
    s.jacobian_product(s.get_state(), wp.array([[1.0, 0, 0], [0, 0, 0]], dtype=wp.vec3), 1.0, 0.0, out)
    np.testing.assert_allclose(out.numpy(), [[-10.0, 0, 0], [10.0, 0, 0]], rtol=1e-6)
