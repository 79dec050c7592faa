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
from . import validate

__all__ = ["Builder"]


def _shape_options():
    """The keywords every collider shape takes (the ``**options`` of ``add_sphere`` and its kin)."""
    from .shapes import Shape
    return Shape.__init__


_PLANES = {"xz": (0, 2), "xy": (0, 1), "yz": (1, 2)}


def _first_bad(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def _parameters_in_range(part, precision) -> None:
    """Refuses a force's or collider's float parameters (its public float and float-array
    attributes) that the precision cannot hold: ``gravity g 1e+39, beyond float32's range``."""
    for key, value in vars(part).items():
        if not key.startswith("_") and (isinstance(value, float) or
                                        isinstance(value, np.ndarray) and value.dtype.kind == "f"):
            validate.in_range(value, precision, None, f"{getattr(part, 'name', type(part).__name__)} {key}")


def _cloth_springs(nx: int, ny: int, shear: bool, bend: bool) -> int:
    """Springs of an nx x ny cloth grid (Python ints: exact at any size)."""
    count = (nx - 1) * ny + nx * (ny - 1)
    if shear:
        count += 2 * (nx - 1) * (ny - 1)
    if bend:
        count += max(nx - 2, 0) * ny + nx * max(ny - 2, 0)
    return count


class Builder:
    """Collects a scene and builds a :class:`ParticleSystem` on a device in a precision."""

    def __init__(self):
        self._pos, self._vel, self._mass = [], [], []
        self._count = 0
        self._nails = []
        self._spring_ends, self._spring_ks, self._spring_kd, self._spring_rest = [], [], [], []
        self._spring_count = 0
        #: Spring family name -> index arrays of its springs (cloth grids: structural, shear, bend).
        self._spring_families = {}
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

    @validate.keywords()
    def add_particle(self, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), mass: float = 1.0) -> int:
        """Adds one particle; returns its index. Position [m], velocity [m/s], mass [kg]."""
        x = validate.vec3s(position, 1, "add_particle: position", finite=False)
        v = validate.vec3s(velocity, 1, "add_particle: velocity", finite=False)
        return int(self.add_particles(x, v, validate.number(mass, "add_particle: mass"))[0])

    @validate.keywords()
    def add_particles(self, positions, velocities=None, masses=1.0) -> np.ndarray:
        """Adds particles from arrays of shape (n, 3); returns their indices, shape (n,)."""
        x = validate.vec3s(positions, None, "add_particles: positions", finite=False)
        n = len(x)
        validate.memory(f"add_particles: {n:,} particles", self._count + n, self._spring_count)
        v = np.zeros((n, 3)) if velocities is None else validate.vec3s(velocities, n, "add_particles: velocities",
                                                                        finite=False)
        m = validate.reals(masses, n, "add_particles: masses")
        self._pos.append(x)
        self._vel.append(v)
        self._mass.append(m)
        idx = np.arange(self._count, self._count + n, dtype=np.int64)
        self._count += n
        return idx

    def spring_families(self) -> dict:
        """Spring family name (``"structural"``, ``"shear"``, ``"bend"``) -> the indices of its springs,
        shape [count]; the cloth grids record theirs (``pd.Batch`` varies a family's stiffness)."""
        return {name: np.concatenate(parts) for name, parts in self._spring_families.items()}

    @validate.keywords()
    def nail(self, i) -> None:
        """Pins particle(s) in place: an index or an index array."""
        self._nails.append(validate.indices(i, "nail", self._count))

    # --- springs ---------------------------------------------------------------------------

    @validate.keywords()
    def add_spring(self, i: int, j: int, stiffness: float, damping: float = 0.0, rest_length=None) -> int:
        """Adds a damped spring between particles i and j; returns its index.

        Args:
            stiffness: ks [N/m]. damping: kd [N s/m].
            rest_length: r [m]; the current distance between the particles if None.
        """
        rest = None if rest_length is None else [validate.number(rest_length, "add_spring: rest_length")]
        return int(self.add_springs([validate.count(i, "add_spring: i")], [validate.count(j, "add_spring: j")],
                                    validate.number(stiffness, "add_spring: stiffness"),
                                    validate.number(damping, "add_spring: damping"), rest)[0])

    @validate.keywords()
    def add_springs(self, i, j, stiffness, damping=0.0, rest_length=None) -> np.ndarray:
        """Adds springs between particle arrays i and j; parameters are scalars or arrays.

        Returns the spring indices. ``rest_length=None`` takes the current distances.
        """
        a = validate.indices(i, "add_springs: i")
        b = validate.indices(j, "add_springs: j")
        if a.shape != b.shape:
            raise SceneError(f"add_springs: i has {a.size} indices and j has {b.size}")
        m = a.size
        first = self._spring_count
        validate.memory(f"add_springs: {m:,} springs", self._count, first + m)
        validate.elements(np.stack([a, b], axis=1), self._count, "spring", first=first)
        rest = np.full(m, np.nan) if rest_length is None else validate.reals(rest_length, m, "add_springs: rest_length")
        if rest_length is not None:
            validate.each(rest, "spring", "rest length", first=first)
        ks = validate.reals(stiffness, m, "add_springs: stiffness")
        kd = validate.reals(damping, m, "add_springs: damping")
        validate.each(ks, "spring", "stiffness", first=first)
        validate.each(kd, "spring", "damping", first=first)
        self._spring_ends.append(np.stack([a, b], axis=1))
        self._spring_ks.append(ks)
        self._spring_kd.append(kd)
        self._spring_rest.append(rest)
        self._spring_count += m
        return np.arange(first, first + m, dtype=np.int64)

    @validate.keywords()
    def add_angle_springs(self, a, b, c, stiffness, damping=0.0, rest_angle=None) -> None:
        """Adds angle springs on triples (a, b, c), b the vertex (an n-ary bending force).

        Args:
            stiffness: k [N m/rad]. damping: kd [N m s/rad].
            rest_angle: theta0 [rad]; the current angle if None.
        """
        abc = [validate.indices(q, f"add_angle_springs: {name}") for q, name in ((a, "a"), (b, "b"), (c, "c"))]
        if not (len(abc[0]) == len(abc[1]) == len(abc[2])):
            raise SceneError(f"add_angle_springs: a, b and c have {len(abc[0])}, {len(abc[1])} and {len(abc[2])} indices")
        m = len(abc[0])
        first = sum(len(chunk[0]) for chunk in self._angle)
        validate.counts(f"add_angle_springs: {m:,} angle springs", self._count,
                        elements=((first + m, 3, "angle springs"),))
        e = np.stack(abc, axis=1)
        validate.elements(e, self._count, "angle spring", first=first)
        k = validate.reals(stiffness, m, "add_angle_springs: stiffness")
        kd = validate.reals(damping, m, "add_angle_springs: damping")
        validate.each(k, "angle spring", "stiffness", first=first)
        validate.each(kd, "angle spring", "damping", first=first)
        rest = None
        if rest_angle is not None:
            rest = validate.reals(rest_angle, m, "add_angle_springs: rest_angle")
            validate.each(rest, "angle spring", "rest angle", first=first, maximum=np.pi)
        if m:  # (an empty block would make a force of no elements)
            self._angle.append((e, k, kd, rest))

    # --- cloth -----------------------------------------------------------------------------

    @validate.keywords()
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
        nx = validate.count(nx, "cloth grid nx", minimum=2)
        ny = validate.count(ny, "cloth grid ny", minimum=2)
        spacing = validate.positive(spacing, "cloth grid spacing")
        origin = validate.vec3(origin, "cloth grid origin")
        shear = validate.boolean(shear, "cloth grid shear")
        bend = validate.boolean(bend, "cloth grid bend")
        if not isinstance(plane, str) or plane not in _PLANES:
            raise SceneError(f"cloth grid plane must be one of {sorted(_PLANES)}, got {plane!r}")
        for family, on, k in (("shear", shear, shear_stiffness), ("bend", bend, bend_stiffness)):
            if k is not None and not on:  # (the stiffness was dropped with the springs, in silence)
                raise SceneError(f"cloth grid {family}_stiffness applies to {family} springs, but {family} is False")
        ks = {"stiffness": stiffness, "shear_stiffness": stiffness if shear_stiffness is None else shear_stiffness,
              "bend_stiffness": stiffness if bend_stiffness is None else bend_stiffness, "damping": damping}
        ks = {key: validate.non_negative(value, f"cloth grid {key}") for key, value in ks.items()}
        mass = validate.number(mass, "cloth grid mass")
        validate.memory(f"cloth grid {nx} x {ny}", self._count + nx * ny,
                        self._spring_count + _cloth_springs(nx, ny, shear, bend))
        ax0, ax1 = _PLANES[plane]
        cols, rows = np.meshgrid(np.arange(nx), np.arange(ny))
        pos = np.zeros((ny * nx, 3))
        pos[:, ax0] = cols.reshape(-1) * spacing
        pos[:, ax1] = rows.reshape(-1) * spacing
        pos += origin
        grid = self.add_particles(pos, None, mass).reshape(ny, nx)

        def join(a, b, k, rest, family):
            idx = self.add_springs(a.reshape(-1), b.reshape(-1), k, ks["damping"], rest)
            self._spring_families.setdefault(family, []).append(idx)

        join(grid[:, :-1], grid[:, 1:], ks["stiffness"], spacing, "structural")
        join(grid[:-1, :], grid[1:, :], ks["stiffness"], spacing, "structural")
        if shear:
            join(grid[:-1, :-1], grid[1:, 1:], ks["shear_stiffness"], spacing * np.sqrt(2.0), "shear")
            join(grid[:-1, 1:], grid[1:, :-1], ks["shear_stiffness"], spacing * np.sqrt(2.0), "shear")
        if bend and nx > 2:
            join(grid[:, :-2], grid[:, 2:], ks["bend_stiffness"], 2 * spacing, "bend")
        if bend and ny > 2:
            join(grid[:-2, :], grid[2:, :], ks["bend_stiffness"], 2 * spacing, "bend")
        q = grid[:-1, :-1].reshape(-1), grid[:-1, 1:].reshape(-1), grid[1:, :-1].reshape(-1), grid[1:, 1:].reshape(-1)
        self._triangles.append(np.concatenate([np.stack([q[0], q[2], q[1]], 1), np.stack([q[1], q[2], q[3]], 1)]))
        return grid

    # --- forces and colliders --------------------------------------------------------------

    @validate.keywords()
    def add_force(self, force: Force) -> Force:
        """Adds a force object (Gravity, Drag, Field, ...); returns it."""
        if not isinstance(force, Force):
            raise SceneError(f"add_force needs a force object such as pd.Gravity(...), got {force!r}")
        self._forces.append(force)
        return force

    @validate.keywords()
    def add_collider(self, collider):
        """Adds a collider object (see ``add_plane``); returns it."""
        self._colliders.append(validate.collider(collider, "add_collider"))
        return collider

    @validate.keywords()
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

    # --- shapes (particledyn/shapes.py) -----------------------------------------------------

    def _add_shape(self, cls, *args, **options):
        from . import shapes
        kind = getattr(shapes, cls)
        count = sum(isinstance(c, kind) for c in self._colliders)
        options.setdefault("label", f"{kind.kind} {count}")
        return self.add_collider(kind(*args, **options))

    @validate.keywords(passes_to=_shape_options)
    def add_sphere(self, center, radius: float, restitution: float = 0.5, friction: float = 0.0, **options):
        """Adds a sphere collider of ``radius`` [m] about ``center`` [m]; returns it.

        Options (all colliders): ``thickness=0.0`` [m], ``velocity=`` [m/s] and ``angular_velocity=``
        [rad/s] (constant, about the center) or ``motion=`` (a ``@wp.func (t) -> (offset, velocity)``),
        ``contact_distance``, ``contact_speed``. See :class:`particledyn.shapes.Shape`.
        """
        return self._add_shape("Sphere", center, radius, restitution=restitution, friction=friction, **options)

    @validate.keywords(passes_to=_shape_options)
    def add_box(self, center, half_extents, restitution: float = 0.5, friction: float = 0.0, **options):
        """Adds a box collider (axis-aligned at t = 0) of ``half_extents`` [m] about ``center`` [m]; returns it."""
        return self._add_shape("Box", center, half_extents, restitution=restitution, friction=friction, **options)

    @validate.keywords(passes_to=_shape_options)
    def add_capsule(self, a, b_end, radius: float, restitution: float = 0.5, friction: float = 0.0, **options):
        """Adds a capsule collider: the points within ``radius`` [m] of the segment ``a`` .. ``b_end`` [m]."""
        return self._add_shape("Capsule", a, b_end, radius, restitution=restitution, friction=friction, **options)

    @validate.keywords(passes_to=_shape_options)
    def add_mesh_collider(self, vertices, faces, restitution: float = 0.5, friction: float = 0.0, **options):
        """Adds a static triangle-mesh collider: ``vertices`` [V, 3] [m], ``faces`` [F, 3] (counter-clockwise
        seen from outside); inside by winding number (need not be watertight). Returns it."""
        return self._add_shape("MeshCollider", vertices, faces, restitution=restitution, friction=friction,
                               **options)

    @validate.keywords(passes_to=_shape_options)
    def add_sdf_collider(self, fn, restitution: float = 0.5, friction: float = 0.0, **options):
        """Adds a user signed-distance collider: ``fn`` a ``@wp.func (x, t) -> (distance [m], normal)``."""
        return self._add_shape("SDFCollider", fn, restitution=restitution, friction=friction, **options)

    @validate.keywords()
    def add_cloth_mesh(self, vertices, faces, *, density: float = 0.1, stiffness: float = 1000.0,
                       damping: float = 0.1, bend_stiffness: float | None = None,
                       shear_stiffness: float | None = None, weld: float | None = None) -> np.ndarray:
        """Adds a cloth from a triangle or quad mesh; returns the particle indices of its vertices, shape [V]
        (with ``weld``, vertex k's particle: merged vertices share one).

        Structural springs on the unique edges, shear springs across each quad's diagonals, bending as
        flip springs (between the two vertices opposite each interior edge); masses from the area
        (density [kg/m^2], a third of each triangle's area to each of its corners, quads split in two);
        rest lengths from the mesh. See :func:`particledyn.meshes.cloth_springs`.

        Args:
            vertices: [V, 3] [m]. faces: [F, 3] triangles or [F, 4] quads (vertex indices).
            density: Areal density [kg/m^2]. stiffness, damping: Structural ks [N/m], kd [N s/m]
                (shear and bend springs share the damping).
            bend_stiffness, shear_stiffness: ks of the flip and shear springs (default ``stiffness``;
                0 leaves them out).
            weld: Merge vertices closer than this [m] first (sewn panels).

        Raises:
            SceneError: naming the item: out-of-range indices, NaN coordinates, zero-area faces,
                non-manifold edges, isolated vertices.
        """
        from .meshes import check_mesh, cloth_springs, weld_vertices
        density = validate.positive(density, "cloth mesh density")
        ks = validate.non_negative(stiffness, "cloth mesh stiffness")
        kd = validate.non_negative(damping, "cloth mesh damping")
        kb = ks if bend_stiffness is None else validate.non_negative(bend_stiffness, "cloth mesh bend_stiffness")
        kq = ks if shear_stiffness is None else validate.non_negative(shear_stiffness, "cloth mesh shear_stiffness")
        where = None  # with weld: each given vertex's index among the kept ones
        if weld is not None:
            vertices, faces, where = weld_vertices(vertices, faces, validate.non_negative(weld, "cloth mesh weld"),
                                                   index=True)
        vertices, faces = check_mesh(vertices, faces, "cloth mesh")
        net = cloth_springs(vertices, faces)
        if shear_stiffness is not None and kq > 0 and not len(net.shear):  # (it was dropped, in silence)
            raise SceneError("cloth mesh shear_stiffness applies to the shear springs across quads, but the mesh has "
                             "no quads")
        if bend_stiffness is not None and kb > 0 and not len(net.bend):
            raise SceneError("cloth mesh bend_stiffness applies to the flip springs across interior edges, but the mesh "
                             "has none")
        validate.memory("cloth mesh", self._count + len(vertices), self._spring_count + len(net.structural)
                        + len(net.shear) + len(net.bend))
        idx = self.add_particles(vertices, None, density * net.area)
        for pairs, k in ((net.structural, ks), (net.shear, kq), (net.bend, kb)):
            if len(pairs) and (k > 0 or pairs is net.structural):
                self.add_springs(idx[pairs[:, 0]], idx[pairs[:, 1]], k, kd,
                                 np.linalg.norm(vertices[pairs[:, 0]] - vertices[pairs[:, 1]], axis=1))
        self._triangles.append(idx[net.triangles])
        # (the particle of every given vertex: the welded mesh's own indices were returned, so idx[k] named
        # another vertex's particle past the first merged one)
        return idx if where is None else idx[where]

    # --- build -----------------------------------------------------------------------------

    @validate.keywords()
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
                raise validate.item_error(f"particle {k} has a non-finite {what} {tuple(float(c) for c in arr[k])}",
                                          "particle", k)
            validate.in_range(arr, prec, "particle", what)
        bad = np.isnan(m) | (m < 0) | (~nailed & ~(np.isfinite(m) & (m > 0)))
        if bad.any():
            k = _first_bad(bad)
            raise validate.item_error(f"particle {k} has mass {float(m[k])!r} (must be finite and > 0, or the particle "
                                      f"nailed)", "particle", k)
        free = np.where(nailed, 1.0, m)
        validate.in_range(free, prec, "particle", "mass")
        validate.in_range(1.0 / free, prec, "particle", "inverse mass")
        if dev.is_cuda:
            validate.memory("the scene", self._count, self._spring_count, limit=dev.total_memory, where="GPU memory",
                            particle_bytes=validate.DEVICE_PARTICLE_SCALARS * np.dtype(prec.np_dtype).itemsize,
                            spring_bytes=validate.DEVICE_SPRING_BYTES)

        forces: list[Force] = []
        shortest = 0.0
        if self._spring_count:
            ends = np.concatenate(self._spring_ends)
            rest = np.concatenate(self._spring_rest)
            unset = np.isnan(rest)
            if unset.any():
                with np.errstate(over="ignore"):  # a distance beyond the range: inf, refused below by name
                    rest[unset] = np.linalg.norm(x[ends[unset, 0]] - x[ends[unset, 1]], axis=1)
            ks, kd = np.concatenate(self._spring_ks), np.concatenate(self._spring_kd)
            for values, name in ((ks, "stiffness"), (kd, "damping"), (rest, "rest length")):
                validate.in_range(values, prec, "spring", name)
            shortest = float(rest[rest > 0].min()) if (rest > 0).any() else 0.0
            forces.append(Springs(ends, ks, kd, rest))
        if self._angle:
            elems = np.concatenate([e for e, *_ in self._angle])
            # a rest angle taken from the positions needs both arms of non-zero length (else it was 0)
            measured = np.concatenate([np.full(len(e), r is None) for e, _, _, r in self._angle])
            arms = x[elems[:, [0, 2]]] - x[elems[:, 1]][:, None, :]  # [count, 2, 3]
            bad = measured & (arms == 0.0).all(axis=2).any(axis=1)
            if bad.any():
                k = _first_bad(bad)
                a, vertex, c = (int(i) for i in elems[k])
                other = a if (arms[k, 0] == 0.0).all() else c
                raise validate.item_error(f"angle spring {k} ({a}, {vertex}, {c}): particle {other} is at the vertex "
                                          f"{vertex}'s position, so its rest angle is undefined: separate them or give "
                                          f"rest_angle", "angle spring", k)
            rest = np.concatenate([angles_of(x, e) if r is None else r for e, _, _, r in self._angle])
            k, kd = np.concatenate([k for _, k, _, _ in self._angle]), np.concatenate([kd for _, _, kd, _ in self._angle])
            for values, name in ((k, "stiffness"), (kd, "damping")):
                validate.in_range(values, prec, "angle spring", name)
            forces.append(AngleSprings(elems, k, kd, rest))
        validate.resolution(x, shortest, prec)
        for part in self._forces + self._colliders:  # (the springs made here were checked as they were added)
            try:
                part.validate(self._count)
                _parameters_in_range(part, prec)
            except SceneError as e:  # (which part: a scene file names the table that added it)
                if getattr(e, "part", None) is None:
                    e.part = part
                raise
        forces += self._forces
        triangles = np.concatenate(self._triangles).astype(np.int32) if self._triangles else None
        return ParticleSystem(positions=x, velocities=v, masses=m, nailed=nailed, forces=forces,
                              colliders=list(self._colliders), device=dev, precision=prec, triangles=triangles)

    # --- self-contact ----------------------------------------------------------------------

    @validate.keywords()
    def self_contact(self, thickness: float, *, stiffness: float = 1000.0, damping: float = 0.0, rings: int = 1,
                     margin: float | None = None, capacity: int = 24):
        """Turns on self-contact (opt-in: it costs neighbour lists, rebuilt as particles move, walked
        at each evaluation):
        particles closer than ``thickness`` repel unless the spring graph joins them within ``rings``
        hops. Calling it again replaces the settings. Returns the :class:`SelfContact` force.

        Args:
            thickness: h [m] > 0. stiffness: k [N/m] > 0 (f = k (h - d) per pair).
            damping: c [N s/m] >= 0 on the pair's normal relative velocity.
            rings: Spring-graph hops excluded (1: particles joined by a spring).
            margin: The neighbour lists' slack [m] (partners within h + margin, rebuilt once a particle
                moved margin / 2); None: h. See docs/collisions.md.
            capacity: Partners a particle's list holds (a particle with more walks the grid's cells).
        """
        from .forces.contact import SelfContact

        force = SelfContact(thickness, stiffness=stiffness, damping=damping, rings=rings, margin=margin,
                            capacity=capacity)
        self._forces = [f for f in self._forces if not isinstance(f, SelfContact)]
        return self.add_force(force)
