"""Kernels of the force objects (particledyn/forces/), one module per force family."""
