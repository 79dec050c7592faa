"""Kernels of the solvers (particledyn/solvers/), one module per solver family."""
