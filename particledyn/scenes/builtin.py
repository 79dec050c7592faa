"""Built-in scenes without colliders: hanging cloth, rope, random spring network.

Each is a function ``(size, seed) -> Builder``; physical sizes and total masses stay fixed as the
size grows, so a larger size is a finer version of the same scene (with higher frequencies, hence
a smaller stable dt: see :func:`particledyn.scenes.default_dt`). No Python loops over particles
or springs: everything is built from NumPy arrays.
"""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..errors import SceneError
from ..forces import Drag, Gravity

__all__ = ["hanging_cloth", "rope", "spring_network", "knn_pairs"]

GRAVITY = (0.0, -9.81, 0.0)


def hanging_cloth(size: int = 20, seed: int = 0, *, width: float = 1.0, total_mass: float = 0.25,
                  stiffness: float = 200.0, damping: float = 0.02) -> Builder:
    """A horizontal square cloth, ``width`` [m] on a side at height 1.5 m, pinned at its two far
    corners; it swings down under gravity. ``size`` particles per side (>= 2)."""
    n = max(2, int(size))
    b = Builder()
    spacing = width / (n - 1)
    grid = b.add_cloth_grid(n, n, spacing, origin=(-0.5 * width, 1.5, -0.5 * width),
                            mass=total_mass / (n * n), stiffness=stiffness, damping=damping,
                            bend_stiffness=0.1 * stiffness)
    b.nail([grid[0, 0], grid[0, -1]])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(0.02 * total_mass))
    return b


def rope(size: int = 48, seed: int = 0, *, length: float = 1.0, total_mass: float = 0.1,
         axial_stiffness: float = 40.0, damping: float = 0.02, bending_stiffness: float = 2.0e-5) -> Builder:
    """A horizontal rope ``length`` [m] long at height 1.5 m, nailed at its first particle: springs
    between neighbours and angle springs (rest angle pi, i.e. straight) at every inner particle.
    ``size`` particles (>= 3).

    Per-segment parameters follow from resolution-independent ones: spring ks = EA / s and angle
    spring k = EI / s for a segment length s, with ``axial_stiffness`` EA [N] and
    ``bending_stiffness`` EI [N m^2]."""
    n = max(3, int(size))
    b = Builder()
    x = np.zeros((n, 3))
    x[:, 0] = np.linspace(0.0, length, n)
    x[:, 1] = 1.5
    idx = b.add_particles(x, None, total_mass / n)
    segment = length / (n - 1)
    b.add_springs(idx[:-1], idx[1:], axial_stiffness / segment, damping)
    b.add_angle_springs(idx[:-2], idx[1:-1], idx[2:], bending_stiffness / segment, 0.0, np.pi)
    b.nail(idx[0])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(0.05 * total_mass))
    return b


def spring_network(size: int = 2000, seed: int = 0, *, neighbours: int = 6, extent: float = 1.0,
                   total_mass: float = 1.0, stiffness: float = 20.0, damping: float = 0.01,
                   nailed_fraction: float = 0.03) -> Builder:
    """``size`` random points in a cube of side ``extent`` [m] centred 1.5 m up, each joined by a
    spring to its (approximate) ``neighbours`` nearest points; the top ``nailed_fraction`` of the
    points (by height) are nailed, so the network sags like a jelly. Seeded: the same seed gives
    the same network."""
    n = max(2, int(size))
    rng = np.random.default_rng(seed)
    x = (rng.random((n, 3)) - 0.5) * extent + np.array([0.0, 1.5, 0.0])
    b = Builder()
    idx = b.add_particles(x, None, total_mass / n)
    i, j = knn_pairs(x, min(neighbours, n - 1))
    b.add_springs(idx[i], idx[j], stiffness, damping)
    top = np.argsort(-x[:, 1], kind="stable")[: max(1, int(round(nailed_fraction * n)))]
    b.nail(idx[top])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(0.05 * total_mass))
    return b


def _morton_codes(x: np.ndarray, shift: float = 0.0, bits: int = 10) -> np.ndarray:
    """Interleaved-bit (Z-order) codes of points quantized to a 2^bits grid over their bounding box,
    the points shifted by ``shift`` box sizes inside a box grown by the same amount (which moves the
    Z-order's seams)."""
    lo, span = x.min(axis=0), np.ptp(x, axis=0)
    span = np.where(span > 0, span, 1.0)
    q = ((x - lo + shift * span) / ((1.0 + shift) * span) * (2**bits - 1)).astype(np.uint64)
    code = np.zeros(len(x), dtype=np.uint64)
    for bit in range(bits):  # a loop over bits, not over points
        for axis in range(3):
            code |= ((q[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return code


def knn_pairs(x: np.ndarray, k: int, window: int = 12, chunk: int = 32768) -> tuple[np.ndarray, np.ndarray]:
    """Approximate k-nearest-neighbour pairs: each point is joined to the ``k`` nearest among the
    points within ``window`` places of it in two Z-orders (the second one shifted, so that points
    on a seam of one order are close in the other). Returns unique pairs (i, j), i < j, sorted.

    O(n window) work, memory bounded by chunks: a million points take seconds.
    """
    n = len(x)
    if k < 1 or n < 2:
        raise SceneError(f"knn_pairs needs k >= 1 and at least 2 points, got k = {k}, n = {n}")
    window = max(window, k)
    offsets = np.concatenate([np.arange(-window, 0), np.arange(1, window + 1)])
    # rank[o][i]: place of point i in order o; orders[o][r]: the point at place r
    orders = [np.argsort(_morton_codes(x, shift), kind="stable") for shift in (0.0, 1.0 / 3.0)]
    ranks = [np.empty(n, dtype=np.int64) for _ in orders]
    for order, rank in zip(orders, ranks):
        rank[order] = np.arange(n)
    keys = []
    for start in range(0, n, chunk):  # chunks bound the memory; each chunk is vectorized
        pts = np.arange(start, min(n, start + chunk))
        cand = np.concatenate([order[np.clip(rank[pts, None] + offsets[None, :], 0, n - 1)]
                               for order, rank in zip(orders, ranks)], axis=1)
        cand.sort(axis=1)
        d2 = np.sum((x[cand] - x[pts, None, :]) ** 2, axis=2)
        dup = np.zeros_like(cand, dtype=bool)
        dup[:, 1:] = cand[:, 1:] == cand[:, :-1]
        d2[dup | (cand == pts[:, None])] = np.inf
        kk = min(k, n - 1)
        near = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
        j = np.take_along_axis(cand, near, axis=1)
        ok = np.isfinite(np.take_along_axis(d2, near, axis=1))
        i = np.broadcast_to(pts[:, None], j.shape)
        keys.append((np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j))[ok])
    key = np.unique(np.concatenate(keys))
    return key // n, key % n
