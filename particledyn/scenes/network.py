"""The random spring network (a jelly hanging from its top layer), and the approximate
k-nearest-neighbour search that wires it without a Python loop over points."""

from __future__ import annotations

import numpy as np

from ..builder import Builder
from ..errors import SceneError
from ..forces import Drag, Gravity
from ..forces.gravity import GRAVITY
from ..sorting import unique
from .material import check_non_negative, check_positive, check_size, relaxation_time

__all__ = ["spring_network", "knn_pairs"]


def spring_network(size: int = 2000, seed: int = 0, *, extent: float = 1.0, total_mass: float = 1.0,
                   youngs_modulus: float = 175.0, damping_ratio: float = 0.001, drag: float = 0.2,
                   neighbours: int = 6, nailed_fraction: float = 0.03, height: float = 1.5) -> Builder:
    """A random spring network, nailed at its top layer, sags like a jelly under gravity.

    ``size`` random points (>= 2) in a cube of side ``extent`` [m] centred at ``height`` [m],
    each joined by a spring to its (approximate) ``neighbours`` nearest points; the highest
    ``nailed_fraction`` of them are nailed. All springs have ks = 6 E V / sum l^2 (V the cube's
    volume, l the rest lengths), the affine estimate that makes the network's Young's modulus E
    whatever ``size`` is, and kd = tau ks with tau = 2 zeta sqrt(M / (E L)) (the cube as one
    spring E L with mass M; see :mod:`particledyn.scenes.material`). Seeded: the same seed gives
    the same network.

    Args:
        size: Particles.
        seed: Seed of the random points.
        extent: Side L of the cube [m].
        total_mass: Mass M of the network [kg] (each particle M / size).
        youngs_modulus: E [Pa].
        damping_ratio: Damping ratio of the cube's stretch mode.
        drag: Drag rate [1/s]: each particle has drag k = drag * m.
        neighbours: Springs per point to its nearest points (pairs found twice count once).
        nailed_fraction: Fraction of the points (the highest) that are nailed.
        height: Height of the cube's centre [m].
    """
    n = check_size(size, 2, "particles", "spring_network")
    check_positive("spring_network", extent=extent, total_mass=total_mass, youngs_modulus=youngs_modulus)
    check_non_negative("spring_network", drag=drag, nailed_fraction=nailed_fraction)
    if int(neighbours) < 1:
        raise SceneError(f"spring_network: neighbours must be >= 1, got {neighbours!r}")
    tau = relaxation_time(damping_ratio, youngs_modulus * extent, total_mass, "spring_network")
    rng = np.random.default_rng(seed)
    x = (rng.random((n, 3)) - 0.5) * extent + np.array([0.0, height, 0.0])
    b = Builder()
    m = total_mass / n
    idx = b.add_particles(x, None, m)
    i, j = knn_pairs(x, min(int(neighbours), n - 1))
    ks = 6.0 * youngs_modulus * extent**3 / np.sum((x[i] - x[j]) ** 2)
    b.add_springs(idx[i], idx[j], ks, tau * ks)
    top = np.argsort(-x[:, 1], kind="stable")[: max(1, int(round(nailed_fraction * n)))]
    b.nail(idx[top])
    b.add_force(Gravity(GRAVITY))
    b.add_force(Drag(drag * m))
    return b


def _morton_codes(x: np.ndarray, shift: float, bits: int = 11) -> np.ndarray:
    """Interleaved-bit (Z-order) codes of points quantized to a 2^bits grid over a box twice the
    size of their bounding box, the points shifted by ``shift`` bounding-box sizes inside it."""
    lo, span = x.min(axis=0), np.ptp(x, axis=0)
    span = np.where(span > 0, span, 1.0)
    q = ((x - lo + shift * span) / (2.0 * span) * (2**bits - 1)).astype(np.uint64)
    code = np.zeros(len(x), dtype=np.uint64)
    for bit in range(bits):  # a loop over bits, not over points
        for axis in range(3):
            code |= ((q[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return code


def knn_pairs(x: np.ndarray, k: int, window: int = 12, chunk: int = 16384) -> tuple[np.ndarray, np.ndarray]:
    """Approximate k-nearest-neighbour pairs: each point is joined to the ``k`` nearest among the
    points within ``window`` places of it in four Z-orders. Returns unique pairs (i, j), i < j, sorted.

    The orders are Chan's shifted quadtrees: the points shifted by 0, 1/4, 2/4 and 3/4 of their
    bounding box inside a box twice its size. In 3-D, d + 1 = 4 such shifts guarantee that any two
    points lie, for one of the shifts, in a common quadtree cell of a size proportional to their
    distance, so no plane of the box is a seam in every order (with fewer orders, the points on
    either side of a seam such as y = 1/2 are rarely joined, and a network wired so tears there).

    O(n window) work, memory bounded by chunks: a million points take seconds.
    """
    n = len(x)
    if k < 1 or n < 2:
        raise SceneError(f"knn_pairs needs k >= 1 and at least 2 points, got k = {k}, n = {n}")
    window = max(window, k)
    offsets = np.concatenate([np.arange(-window, 0), np.arange(1, window + 1)])
    # rank[o][i]: place of point i in order o; orders[o][r]: the point at place r
    orders = [np.argsort(_morton_codes(x, shift), kind="stable") for shift in (0.0, 1.0 / 3.0, 2.0 / 3.0)]
    ranks = [np.empty(n, dtype=np.int64) for _ in orders]
    for order, rank in zip(orders, ranks):
        rank[order] = np.arange(n)
    coords = [np.ascontiguousarray(x[:, axis], dtype=np.float64) for axis in range(3)]
    keys = []
    for start in range(0, n, chunk):  # chunks bound the memory; each chunk is vectorized
        pts = np.arange(start, min(n, start + chunk))
        cand = np.concatenate([order[np.clip(rank[pts, None] + offsets[None, :], 0, n - 1)]
                               for order, rank in zip(orders, ranks)], axis=1)
        cand.sort(axis=1)
        d2 = np.zeros(cand.shape)
        for c in coords:  # |x_cand - x_pt|^2 one coordinate at a time (5x faster than on (m, w, 3) arrays)
            d = c[cand]
            d -= c[pts, None]
            d *= d
            d2 += d
        dup = np.zeros_like(cand, dtype=bool)
        dup[:, 1:] = cand[:, 1:] == cand[:, :-1]
        d2[dup | (cand == pts[:, None])] = np.inf
        kk = min(k, n - 1)
        near = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
        j = np.take_along_axis(cand, near, axis=1)
        ok = np.isfinite(np.take_along_axis(d2, near, axis=1))
        i = np.broadcast_to(pts[:, None], j.shape)
        keys.append((np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j))[ok])
    key = unique(np.concatenate(keys))
    return key // n, key % n
