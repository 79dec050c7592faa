"""``sweep --grid`` of many worlds: the product of the ranges was built as a Python list of tuples before the
worlds were counted against memory, so ``--worlds 4096 --grid`` with two ranges (16,777,216 worlds) took 8 s and
2 GB before its one-line refusal. The product is now counted first and built by NumPy (the same worlds, in the same
order)."""

import itertools
import tracemalloc

import numpy as np

from particledyn import cli
from particledyn.sweep import sweep_values
from hostile import one_error_line


def test_a_grid_beyond_memory_is_refused_before_the_product_is_built(tmp_path, capsys):
    argv = ["sweep", "rope", "--worlds", "4096", "--grid", "--vary", "gravity=-5:-15", "--vary", "drag=0:1",
            "--steps", "2", "--out", str(tmp_path / "o"), "--quiet"]
    tracemalloc.start()
    try:
        status = cli.main(argv)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    line = one_error_line(capsys)
    assert status == 2 and "16,777,216 worlds of 48 particles" in line, line
    assert peak < 50e6, peak  # (was ~2 GB: 16.7 M tuples)
    assert not (tmp_path / "o").exists()


def test_the_grids_worlds_are_the_product_in_order():
    got = sweep_values(["gravity=-5:-15", "drag=0:1"], 3, True)
    axes = [np.linspace(-5, -15, 3), np.linspace(0, 1, 3)]
    want = np.array(list(itertools.product(*axes)))
    assert np.array_equal(got["gravity"], want[:, 0]) and np.array_equal(got["drag"], want[:, 1])
