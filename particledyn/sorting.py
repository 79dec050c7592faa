"""Distinct integer keys by a sort.

NumPy 2.3+ answers a plain ``np.unique(a)`` of an integer array by hashing, which on large arrays
of wide keys (pair keys ``i * n + j`` of a million-particle cloth) is 10-50x slower than sorting:
13 M int64 keys take ~18 s hashed and ~0.4 s sorted on the 2-core CI machine. The build paths that
deduplicate pair keys (the system matrix's pattern, contact exclusions, mesh edges) call
:func:`unique` instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unique"]


def unique(keys: np.ndarray) -> np.ndarray:
    """The sorted distinct values of a 1-D integer array (``np.unique(keys)``, through a sort)."""
    keys = np.sort(np.asarray(keys).reshape(-1))
    if len(keys) < 2:
        return keys
    keep = np.empty(len(keys), dtype=bool)
    keep[0] = True
    np.not_equal(keys[1:], keys[:-1], out=keep[1:])
    return keys[keep]
