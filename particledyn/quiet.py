"""Quiet Warp start-up, shared by the library, the command line and the example scripts.

particledyn starts Warp itself, quietly, the first time a public name (``pd.Builder``, ...) or a
:class:`~particledyn.ParticleSystem` needs it: no banner, no module-load lines and no
missing-driver warning on a machine without a GPU. Warp's messages come back with
``pd.init_warp(verbose=True)`` (``--verbose`` on the command line and in the examples) before
anything else, or by starting Warp yourself (``wp.init()``) first.
"""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["init_warp", "start_quietly", "warp_started", "silenced_stderr"]


def init_warp(verbose: bool = False) -> None:
    """Initializes Warp, quietly unless ``verbose``: no banner, no module-load lines, and no
    CUDA-driver warning on machines without a GPU (Warp's native init writes it straight to file
    descriptor 2, so that is silenced for the call too)."""
    import warp as wp

    if verbose:
        wp.config.quiet = False
        wp.init()
        return
    wp.config.quiet = True  # Warp < 1.10
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    with silenced_stderr():
        wp.init()


def warp_started() -> bool:
    """Whether Warp's runtime has started (by :func:`init_warp`, ``wp.init()`` or a first array)."""
    import warp as wp

    return getattr(sys.modules[wp.init.__module__], "runtime", None) is not None


def start_quietly() -> None:
    """:func:`init_warp` (quiet) unless Warp has started already: what particledyn calls before it
    first needs Warp, so that a script prints only what it prints itself."""
    if not warp_started():
        init_warp(verbose=False)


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
