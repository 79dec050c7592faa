"""Quiet Warp start-up, shared by the command line and the example scripts."""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["init_warp", "silenced_stderr"]


def init_warp(verbose: bool = False) -> None:
    """Initializes Warp, quietly unless ``verbose``: no banner, no module-load lines, and no
    CUDA-driver warning on machines without a GPU (Warp's native init writes it straight to file
    descriptor 2, so that is silenced for the call too)."""
    import warp as wp

    if verbose:
        wp.init()
        return
    wp.config.quiet = True  # Warp < 1.10
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    with silenced_stderr():
        wp.init()


@contextlib.contextmanager
def silenced_stderr():
    """File descriptor 2 to /dev/null for the block (native libraries write there directly)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
