"""The scene builder: particles, springs, forces, nails and colliders, then ``build``.

Everything is stored as NumPy chunks and concatenated once at build time; no method loops over
particles or springs in Python, so a million-spring cloth builds in seconds.
"""

from __future__ import annotations

import numpy as np

from .colliders import Planes
from .errors import SceneError
from .forces import AngleSprings, Force, Springs
from .forces.angle import angles_of
from .precision import resolve_device, resolve_precision
from .system import ParticleSystem

__all__ = ["Builder"]

_PLANES = {"xz": (0, 2), "xy": (0, 1), "yz": (1, 2)}


def _as_vec3s(values, count: int | None, what: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1 and a.shape == (3,) and count is not None:
        a = np.broadcast_to(a, (count, 3))
    if a.ndim != 2 or a.shape[1] != 3 or (count is not None and a.shape[0] != count):
        want = f"({count}, 3)" if count is not None else "(n, 3)"
        raise SceneError(f"{what} must have shape {want}, got {np.shape(values)}")
    return np.array(a)


def _per_item(values, count: int, what: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    try:
        return np.array(np.broadcast_to(a, (count,)))
    except ValueError:
        raise SceneError(f"{what} must be a scalar or have {count} values, got shape {a.shape}") from None


def _first_bad(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def _indices(values, what: str) -> np.ndarray:
    """Particle indices as a flat int64 array; floats must be whole numbers, bools are refused."""
    a = np.atleast_1d(np.asarray(values))
    if a.dtype.kind == "f":
        whole = np.isfinite(a) & (a == np.floor(a))
        if not whole.all():
            raise SceneError(f"{what} must be integers, got {float(a.reshape(-1)[_first_bad(~whole.reshape(-1))])!r}")
    elif a.dtype.kind not in "iu" and a.size:
        raise SceneError(f"{what} must be integers, got {a.reshape(-1)[0]!r}")
    return a.astype(np.int64).reshape(-1)


class Builder:
    """Collects a scene and builds a :class:`ParticleSystem` on a device in a precision."""

    def __init__(self):
        self._pos, self._vel, self._mass = [], [], []
        self._count = 0
        self._nails = []
        self._spring_ends, self._spring_ks, self._spring_kd, self._spring_rest = [], [], [], []
        self._spring_count = 0
        self._angle = []  # (elems, k, kd, rest or None)
        self._forces: list[Force] = []
        self._colliders = []
        self._triangles = []

    # --- particles -------------------------------------------------------------------------

    @property
    def particle_count(self) -> int:
        return self._count

    @property
    def spring_count(self) -> int:
        return self._spring_count

    def add_particle(self, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), mass: float = 1.0) -> int:
        """Adds one particle; returns its index. Position [m], velocity [m/s], mass [kg]."""
        return int(self.add_particles([position], [velocity], mass)[0])

    def add_particles(self, positions, velocities=None, masses=1.0) -> np.ndarray:
        """Adds particles from arrays of shape (n, 3); returns their indices, shape (n,)."""
        x = _as_vec3s(positions, None, "positions")
        n = len(x)
        v = np.zeros((n, 3)) if velocities is None else _as_vec3s(velocities, n, "velocities")
        m = _per_item(masses, n, "masses")
        self._pos.append(x)
        self._vel.append(v)
        self._mass.append(m)
        idx = np.arange(self._count, self._count + n, dtype=np.int64)
        self._count += n
        return idx

    def nail(self, i) -> None:
        """Pins particle(s) in place: an index or an index array."""
        idx = _indices(i, "nail: particle indices")
        bad = (idx < 0) | (idx >= self._count)
        if bad.any():
            raise SceneError(f"cannot nail particle {idx[_first_bad(bad)]}: it does not exist "
                             f"(particle_count = {self._count})")
        self._nails.append(idx)

    # --- springs ---------------------------------------------------------------------------

    def add_spring(self, i: int, j: int, stiffness: float, damping: float = 0.0, rest_length=None) -> int:
        """Adds a damped spring between particles i and j; returns its index.

        Args:
            stiffness: ks [N/m]. damping: kd [N s/m].
            rest_length: r [m]; the current distance between the particles if None.
        """
        return int(self.add_springs([i], [j], stiffness, damping, None if rest_length is None else [rest_length])[0])

    def add_springs(self, i, j, stiffness, damping=0.0, rest_length=None) -> np.ndarray:
        """Adds springs between particle arrays i and j; parameters are scalars or arrays.

        Returns the spring indices. ``rest_length=None`` takes the current distances.
        """
        a = _indices(i, "add_springs: i")
        b = _indices(j, "add_springs: j")
        if a.shape != b.shape:
            raise SceneError(f"add_springs: i has {a.size} indices and j has {b.size}")
        m = a.size
        first = self._spring_count
        bad = (a < 0) | (a >= self._count) | (b < 0) | (b >= self._count)
        if bad.any():
            s = _first_bad(bad)
            raise SceneError(f"spring {first + s} joins particle {a[s]} to particle {b[s]}, "
                             f"but there are only {self._count} particles")
        same = a == b
        if same.any():
            s = _first_bad(same)
            raise SceneError(f"spring {first + s} joins particle {a[s]} to particle {b[s]}")
        rest = np.full(m, np.nan) if rest_length is None else _per_item(rest_length, m, "rest_length")
        if rest_length is not None:
            self._check_nonneg("spring", first, "rest length", rest)
        ks = _per_item(stiffness, m, "stiffness")
        kd = _per_item(damping, m, "damping")
        self._check_nonneg("spring", first, "stiffness", ks)
        self._check_nonneg("spring", first, "damping", kd)
        self._spring_ends.append(np.stack([a, b], axis=1))
        self._spring_ks.append(ks)
        self._spring_kd.append(kd)
        self._spring_rest.append(rest)
        self._spring_count += m
        return np.arange(first, first + m, dtype=np.int64)

    def add_angle_springs(self, a, b, c, stiffness, damping=0.0, rest_angle=None) -> None:
        """Adds angle springs on triples (a, b, c), b the vertex (an n-ary bending force).

        Args:
            stiffness: k [N m/rad]. damping: kd [N m s/rad].
            rest_angle: theta0 [rad]; the current angle if None.
        """
        abc = [_indices(q, f"add_angle_springs: {name}") for q, name in ((a, "a"), (b, "b"), (c, "c"))]
        if not (len(abc[0]) == len(abc[1]) == len(abc[2])):
            raise SceneError(f"add_angle_springs: a, b and c have {len(abc[0])}, {len(abc[1])} and {len(abc[2])} indices")
        e = np.stack(abc, axis=1)
        m = len(e)
        first = sum(len(chunk[0]) for chunk in self._angle)
        bad = ((e < 0) | (e >= self._count)).any(axis=1)
        if bad.any():
            k = _first_bad(bad)
            raise SceneError(f"angle spring {first + k} uses particles {tuple(int(q) for q in e[k])}, "
                             f"but there are only {self._count} particles")
        self._angle.append((e, _per_item(stiffness, m, "stiffness"), _per_item(damping, m, "damping"),
                            None if rest_angle is None else _per_item(rest_angle, m, "rest_angle")))

    @staticmethod
    def _check_nonneg(what, first, name, values):
        bad = ~np.isfinite(values) | (values < 0)
        if bad.any():
            k = _first_bad(bad)
            raise SceneError(f"{what} {first + k} has {name} {float(values[k])!r} (must be finite and >= 0)")

    # --- cloth -----------------------------------------------------------------------------

    def add_cloth_grid(self, nx: int, ny: int, spacing: float, origin=(0.0, 0.0, 0.0), *, mass: float = 0.01,
                       stiffness: float = 1000.0, damping: float = 0.1, shear: bool = True, bend: bool = True,
                       shear_stiffness: float | None = None, bend_stiffness: float | None = None,
                       plane: str = "xz") -> np.ndarray:
        """Adds a rectangular cloth of nx * ny particles; returns the (ny, nx) index array.

        Columns run along the plane's first axis, rows along its second (for ``plane="xz"``,
        horizontal for y-up: columns along +x, rows along +z from ``origin``). Structural springs
        join neighbours, shear springs the diagonals, bend springs particles two apart; rest
        lengths are the grid distances.

        Args:
            nx, ny: Particles per row and per column (>= 2).
            spacing: Grid spacing [m].
            origin: Position of particle (0, 0) [m].
            mass: Mass per particle [kg].
            stiffness, damping: Structural spring ks [N/m], kd [N s/m] (shear and bend springs use
                the same damping, and ``shear_stiffness`` / ``bend_stiffness`` or ``stiffness``).
            plane: "xz", "xy" or "yz".
        """
        if int(nx) < 2 or int(ny) < 2:
            raise SceneError(f"cloth grid needs nx, ny >= 2, got {nx} x {ny}")
        if not np.isfinite(spacing) or spacing <= 0:
            raise SceneError(f"cloth grid spacing must be > 0, got {spacing!r}")
        if plane not in _PLANES:
            raise SceneError(f"cloth grid plane must be one of {sorted(_PLANES)}, got {plane!r}")
        nx, ny = int(nx), int(ny)
        ax0, ax1 = _PLANES[plane]
        cols, rows = np.meshgrid(np.arange(nx), np.arange(ny))
        pos = np.zeros((ny * nx, 3))
        pos[:, ax0] = cols.reshape(-1) * spacing
        pos[:, ax1] = rows.reshape(-1) * spacing
        pos += np.asarray(origin, dtype=np.float64)
        grid = self.add_particles(pos, None, mass).reshape(ny, nx)

        def join(a, b, k, rest):
            self.add_springs(a.reshape(-1), b.reshape(-1), k, damping, rest)

        join(grid[:, :-1], grid[:, 1:], stiffness, spacing)
        join(grid[:-1, :], grid[1:, :], stiffness, spacing)
        if shear:
            ks = stiffness if shear_stiffness is None else shear_stiffness
            join(grid[:-1, :-1], grid[1:, 1:], ks, spacing * np.sqrt(2.0))
            join(grid[:-1, 1:], grid[1:, :-1], ks, spacing * np.sqrt(2.0))
        if bend and nx > 2:
            join(grid[:, :-2], grid[:, 2:], stiffness if bend_stiffness is None else bend_stiffness, 2 * spacing)
        if bend and ny > 2:
            join(grid[:-2, :], grid[2:, :], stiffness if bend_stiffness is None else bend_stiffness, 2 * spacing)
        q = grid[:-1, :-1].reshape(-1), grid[:-1, 1:].reshape(-1), grid[1:, :-1].reshape(-1), grid[1:, 1:].reshape(-1)
        self._triangles.append(np.concatenate([np.stack([q[0], q[2], q[1]], 1), np.stack([q[1], q[2], q[3]], 1)]))
        return grid

    # --- forces and colliders --------------------------------------------------------------

    def add_force(self, force: Force) -> Force:
        """Adds a force object (Gravity, Drag, Field, ...); returns it."""
        if not isinstance(force, Force):
            raise SceneError(f"add_force needs a force object such as pd.Gravity(...), got {force!r}")
        self._forces.append(force)
        return force

    def add_collider(self, collider):
        """Adds a collider object (see ``add_plane``); returns it."""
        self._colliders.append(collider)
        return collider

    def add_plane(self, point, normal, restitution: float = 0.5, friction: float = 0.0) -> int:
        """Adds an infinite plane collider; returns its index among the scene's planes.

        Particles stay on the side ``normal`` points to, bounce off with restitution k_r
        (V' = V_T - k_r V_N), rest on the plane when pushed into it, and feel Coulomb friction
        ``friction`` (mu) while on it. All planes share one :class:`Planes` collider.

        Args:
            point: A point on the plane [m]. normal: Its normal (any non-zero length).
            restitution: k_r in [0, 1]. friction: mu >= 0.
        """
        planes = next((c for c in self._colliders if isinstance(c, Planes)), None)
        if planes is None:
            planes = self.add_collider(Planes())
        return planes.add(point, normal, restitution, friction)

    # --- build -----------------------------------------------------------------------------

    def build(self, device="cpu", precision="float32") -> ParticleSystem:
        """Validates the scene and returns a :class:`ParticleSystem` on ``device`` in ``precision``.

        Raises:
            SceneError: naming the first offending particle, spring or parameter.
        """
        prec = resolve_precision(precision)
        dev = resolve_device(device)
        if self._count == 0:
            raise SceneError("the scene has no particles")
        x = np.concatenate(self._pos)
        v = np.concatenate(self._vel)
        m = np.concatenate(self._mass)
        nailed = np.zeros(self._count, dtype=bool)
        if self._nails:
            nailed[np.concatenate(self._nails)] = True
        for arr, what in ((x, "position"), (v, "velocity")):
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                k = _first_bad(bad)
                raise SceneError(f"particle {k} has a non-finite {what} {tuple(float(c) for c in arr[k])}")
        bad = np.isnan(m) | (m < 0) | (~nailed & ~(np.isfinite(m) & (m > 0)))
        if bad.any():
            k = _first_bad(bad)
            raise SceneError(f"particle {k} has mass {float(m[k])!r} (must be finite and > 0, or the particle nailed)")

        forces: list[Force] = []
        if self._spring_count:
            ends = np.concatenate(self._spring_ends)
            rest = np.concatenate(self._spring_rest)
            unset = np.isnan(rest)
            if unset.any():
                rest[unset] = np.linalg.norm(x[ends[unset, 0]] - x[ends[unset, 1]], axis=1)
            forces.append(Springs(ends, np.concatenate(self._spring_ks), np.concatenate(self._spring_kd), rest))
        if self._angle:
            elems = np.concatenate([e for e, *_ in self._angle])
            rest = np.concatenate([angles_of(x, e) if r is None else r for e, _, _, r in self._angle])
            forces.append(AngleSprings(elems, np.concatenate([k for _, k, _, _ in self._angle]),
                                       np.concatenate([kd for _, _, kd, _ in self._angle]), rest))
        forces += self._forces
        for force in forces:
            force.validate(self._count)
        for collider in self._colliders:
            collider.validate(self._count)
        triangles = np.concatenate(self._triangles).astype(np.int32) if self._triangles else None
        return ParticleSystem(positions=x, velocities=v, masses=m, nailed=nailed, forces=forces,
                              colliders=list(self._colliders), device=dev, precision=prec, triangles=triangles)
