"""Warp kernels of particledyn, one module per family (installed as particledyn.kernels)."""
