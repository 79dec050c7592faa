"""Shape colliders: spheres, boxes, capsules, triangle meshes and user signed-distance functions.

Each shape is one :class:`~particledyn.Collider` (``Builder.add_sphere`` and friends make them),
acting through the same two hooks as :class:`~particledyn.Planes`: a contact force inside
``deriv_eval`` and a response after each step, both against the shape's tangent plane, with the
planes' bounce, rest and Coulomb friction (``kernels/colliders.py``). A swept test (the segment
x0 -> x1 of the step against the shape) puts a particle that entered the shape within a step where
the bounce would have taken it, so none passes through a shape at any speed. A shape may move
rigidly (``velocity=`` and ``angular_velocity=`` about its center, or a ``motion=`` function of
time): the response works in the frame moving with it, so friction carries particles along.

See docs/collisions.md ("Shapes") for the model and its limits.
"""

from __future__ import annotations

import typing
from typing import NamedTuple

import numpy as np
import warp as wp

from . import validate
from .colliders import Collider
from .errors import SceneError
from .fused import Param, Term
from .kernels import shapes as kernels
from .kernels.modules import typed_launch
from .sorting import unique

__all__ = ["Shape", "Sphere", "Box", "Capsule", "MeshCollider", "SDFCollider", "ShapeOutline"]


class ShapeOutline(NamedTuple):
    """What to draw for one shape (the drawing protocol: ``collider.outline()``).

    Attributes:
        kind: "sphere", "box", "capsule", "mesh" or "sdf".
        center: The center at t = 0 [m], shape [3] (mesh and sdf: zeros).
        size: Sphere: (r, r, r); box: half extents; capsule: the half segment (the ends are
            center -/+ size) [m], shape [3]; mesh and sdf: zeros.
        radius: Sphere and capsule radius [m] (box, mesh, sdf: 0); the thickness is apart.
        thickness: The collider's thickness [m] (the surface particles are kept from).
        velocity: Velocity of the center [m/s], shape [3] (see ``motion``).
        angular_velocity: Angular velocity about the center [rad/s], shape [3]: at time t the shape
            is rotated by |w| t about w and centered at center + velocity t.
        motion: The user's motion function of t (offset, velocity) or None.
        vertices, faces: For a mesh: [V, 3] float64 and [F, 3] int32; else None.
    """

    kind: str
    center: np.ndarray
    size: np.ndarray
    radius: float
    thickness: float
    velocity: np.ndarray
    angular_velocity: np.ndarray
    motion: object = None
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _check_func(fn, what: str, arguments: int):
    if not isinstance(fn, wp.Function):
        raise SceneError(f"{what} must be a @wp.func, got {fn!r}")
    if len(fn.input_types) != arguments:
        raise SceneError(f"{what} {fn.key!r} must take {arguments} argument(s), it takes {len(fn.input_types)}")
    return fn


class Shape(Collider):
    """A shape collider (the base of :class:`Sphere`, :class:`Box`, :class:`Capsule`,
    :class:`MeshCollider`, :class:`SDFCollider`).

    Args:
        restitution: k_r in [0, 1]: the fraction of normal velocity (relative to the shape) a bounce keeps.
        friction: Coulomb coefficient mu >= 0 (kinetic while sliding, static at rest).
        thickness: Particles are kept this far from the surface [m] (>= 0).
        velocity: Constant velocity of the shape's center [m/s].
        angular_velocity: Constant angular velocity about the center [rad/s].
        motion: A ``@wp.func (t) -> (offset [m], velocity [m/s])`` of the center (replaces
            ``velocity``): at time t the center is ``center + offset``.
        contact_distance, contact_speed: eps [m] and eps_v [m/s], as for planes.
    """

    kind = "shape"
    _mesh_dtype = wp.uint64  # the terms' `mesh` parameter (a placeholder but for meshes)
    _max_registers = 0  # a cap on the responding fused kernels' CUDA registers (0: none; a closed mesh: 80)

    def __init__(self, *, restitution: float = 0.5, friction: float = 0.0, thickness: float = 0.0,
                 velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), motion=None,
                 contact_distance: float = 1.0e-5, contact_speed: float = 1.0e-3, label: str | None = None):
        label = label or self.kind
        self.label = label
        self.restitution = validate.scalar(restitution, f"{label}: restitution", minimum=0.0, maximum=1.0)
        self.friction = validate.non_negative(friction, f"{label}: friction")
        self.thickness = validate.non_negative(thickness, f"{label}: thickness")
        self.velocity = validate.vec3(velocity, f"{label}: velocity")
        self.angular_velocity = validate.vec3(angular_velocity, f"{label}: angular_velocity")
        self.motion = None if motion is None else _check_func(motion, f"{label}: motion", 1)
        self.contact_distance = validate.positive(contact_distance, f"{label}: contact_distance")
        self.contact_speed = validate.positive(contact_speed, f"{label}: contact_speed")
        self.center = np.zeros(3)
        self.size = np.zeros(3)
        self.radius = 0.0

    @property
    def name(self) -> str:
        return self.label


    @property
    def moving(self) -> bool:
        """Whether the shape moves (a velocity, an angular velocity or a motion function)."""
        return bool(self.motion is not None or self.velocity.any() or self.angular_velocity.any())

    @property
    def reads_time(self) -> bool:
        """Whether its pose reads the time: a moving shape, a user SDF (its t argument)."""
        return self.moving or self.kind == "sdf"

    def _funcs(self):
        return kernels.make_terms(self.kind, self.moving, self.motion)

    def _mesh_param(self):
        """The ``mesh`` parameter of the terms: unused but for meshes (a placeholder)."""
        return wp.uint64(0)

    def _bind(self, system) -> None:
        """Makes (or reuses) the shape kind's functions and reference kernels."""
        spin = float(np.sqrt(np.dot(self.angular_velocity, self.angular_velocity)))
        largest = float(np.finfo(system.precision.np_dtype).max)
        if spin > np.sqrt(largest):  # (the kernels' |w| = sqrt(w . w): w . w beyond the range is inf, the turn NaN)
            w = ", ".join(f"{c:g}" for c in self.angular_velocity)
            raise SceneError(f"{self.label}: angular_velocity ({w}) rad/s is beyond what {system.precision.name} turns "
                             f"(|w|^2 overflows: at most {np.sqrt(largest):.3g} rad/s)")
        speed = spin * self.extent() + float(np.linalg.norm(self.velocity))
        blur = speed * float(np.finfo(system.precision.np_dtype).eps)
        if blur > self.contact_speed:  # (a velocity relative to the surface is rounding beyond it)
            w = ", ".join(f"{c:g}" for c in self.angular_velocity)
            vel = ", ".join(f"{c:g}" for c in self.velocity)
            raise SceneError(f"{self.label}: its surface moves at up to {speed:.3g} m/s (angular_velocity ({w}) rad/s, "
                             f"velocity ({vel}) m/s), where {system.precision.name} resolves a velocity only to "
                             f"{blur:.3g} m/s, coarser than its contact_speed ({self.contact_speed:g} m/s) that tells "
                             f"a particle resting on it from one leaving: contact with it would be rounding; move it "
                             f"more slowly" + (", use float64" if system.precision.name == "float32" else "") +
                             " or give it a larger contact_speed")
        if self.motion is not None:  # (t: float in a float64 system was Warp's code-generation traceback)
            validate.argument_types(self.motion, [system.precision.scalar], f"{self.label}: motion", system.precision,
                                    "annotate t typing.Any (the system's precision)")
        self._contact, self._respond, self._contact_kernel, self._respond_kernel = self._funcs()

    def _params(self, system):
        """The shape's parameters on the device (a :func:`~particledyn.kernels.shapes.shape_params` struct)."""
        p, s = system.precision, system.scalar
        params = kernels.shape_params(p.vec3, p.scalar, self._mesh_dtype)()
        params.center, params.velocity = p.vec3(*self.center), p.vec3(*self.velocity)
        params.omega, params.size = p.vec3(*self.angular_velocity), p.vec3(*self.size)
        round_ = self.kind in ("sphere", "capsule")
        params.radius = s(self.radius + self.thickness if round_ else self.thickness)
        params.curvature = s(1.0 / (self.radius + self.thickness) if round_ else 0.0)
        params.mesh = self._mesh_param()
        params.restitution, params.friction = s(self.restitution), s(self.friction)
        params.eps, params.eps_v = s(self.contact_distance), s(self.contact_speed)
        return params

    def extent(self) -> float:
        """The farthest the surface lies from the center [m] (thickness included)."""
        far = self.radius if self.kind == "sphere" else float(np.linalg.norm(self.size)) + self.radius
        return far + self.thickness

    def validate(self, particle_count: int) -> None:
        """Shapes refer to no particles; parameters were checked when made."""

    def singularity(self, x, v, t: float, dt: float) -> str | None:
        """The shape's own motion, where its surface near the particle (last at ``x``, velocity ``v``) moves more
        than the shape's size in the step (its spin's |w| r dt plus its velocity's): the contact cannot follow a
        surface that jumps past the particle within a step, whatever else the step does. None otherwise (or for a
        motion function: its speed is not known here)."""
        if not self.moving or self.motion is not None:
            return None
        x, v = np.asarray(x, dtype=np.float64), np.asarray(v, dtype=np.float64)
        with np.errstate(all="ignore"):
            center = self.center + self.velocity * t
            r = float(np.linalg.norm(x - center))
            size = max(self.extent(), 1e-300)  # (a ball about the shape)
            spin = float(np.linalg.norm(self.angular_velocity))
            speed = spin * r + float(np.linalg.norm(self.velocity))
            reach = size + (float(np.linalg.norm(v)) + speed) * dt
            if not (r <= reach) or speed * dt <= size:
                return None
        w = ", ".join(f"{c:g}" for c in self.angular_velocity)
        vel = ", ".join(f"{c:g}" for c in self.velocity)
        return (f"the cause is {self.label}'s motion (angular_velocity ({w}) rad/s, velocity ({vel}) m/s): its surface "
                f"by the particle moves {speed * dt:.3g} m in the step (dt = {dt:g} s), more than its size "
                f"({size:g} m), so contact cannot follow it; move the shape more slowly, or take steps in which "
                f"its surface moves less than its size")

    def apply_contact(self, system, x, v, t, f_out) -> None:
        """Contact force: F' = F_T for particles on the surface, moving along it and pushed into it."""
        typed_launch(self._contact_kernel, dim=system.particle_count,
                  inputs=[self._params(system), system.free, system.inv_mass, x, v, system.scalar(t)],
                  outputs=[f_out],
                  device=system.device)

    def respond(self, system, x0, v0, a0, dt) -> None:
        """Bounce (swept), rest and friction after a step of ``dt`` [s] from (x0, v0, a0), at
        ``system.time`` (the step's start: the system advances its time after the response)."""
        typed_launch(self._respond_kernel, dim=system.particle_count,
                  inputs=[self._params(system), system.free, x0, v0, a0, system.scalar(dt),
                          system.scalar(system.time)],
                  outputs=[system.x, system.v], device=system.device)

    def fused_terms(self, system) -> dict:
        """``{"contact": Term, "respond": Term}``: the functions the reference kernels call."""
        p = system.precision
        params = (Param("shape", kernels.shape_params(p.vec3, p.scalar, self._mesh_dtype), self._params(system)),)
        cap = self._max_registers
        return {"contact": Term(self._contact, params, kind="contact", timed=True, max_registers=cap),
                "respond": Term(self._respond, params, kind="respond", timed=True, max_registers=cap)}

    def outline(self) -> list[ShapeOutline]:
        """What to draw: one :class:`ShapeOutline`."""
        return [ShapeOutline(self.kind, self.center.copy(), self.size.copy(), float(self.radius),
                             float(self.thickness), self.velocity.copy(), self.angular_velocity.copy(), self.motion)]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.label})"


class Sphere(Shape):
    """A sphere of ``radius`` [m] about ``center`` [m] (see :class:`Shape` for the options)."""

    kind = "sphere"

    def __init__(self, center, radius: float, **options):
        super().__init__(**options)
        self.center = validate.vec3(center, f"{self.label}: center")
        self.radius = validate.positive(radius, f"{self.label}: radius")
        self.size = np.full(3, self.radius)


class Box(Shape):
    """An axis-aligned box (at t = 0) of ``half_extents`` [m] about ``center`` [m]."""

    kind = "box"

    def __init__(self, center, half_extents, **options):
        super().__init__(**options)
        self.center = validate.vec3(center, f"{self.label}: center")
        he = validate.vec3(half_extents, f"{self.label}: half_extents")
        if (he <= 0.0).any():
            raise SceneError(f"{self.label}: half_extents must be > 0, got {tuple(float(c) for c in he)}")
        self.size = he


class Capsule(Shape):
    """The points within ``radius`` [m] of the segment from ``a`` to ``b_end`` [m]."""

    kind = "capsule"

    def __init__(self, a, b_end, radius: float, **options):
        super().__init__(**options)
        a = validate.vec3(a, f"{self.label}: a")
        b = validate.vec3(b_end, f"{self.label}: b_end")
        self.radius = validate.positive(radius, f"{self.label}: radius")
        self.center = 0.5 * (a + b)
        self.size = 0.5 * (b - a)


#: The CUDA register cap of the fused kernels that respond to a closed mesh (kernels.fused.cached_kernel): its
#: sm_90 step needs 96 a thread uncapped (two blocks of 256 an SM), 80 three (88 B spilled: the swept ray's
#: rare path, and one register a query).
CLOSED_MESH_MAX_REGISTERS = 80


def _check_float32_faces(vertices: np.ndarray, faces: np.ndarray, what: str) -> None:
    """Refuses a mesh collider whose float32 corners (its Warp mesh's and face grid's) leave float32's range or
    collapse a face: its edges' squared lengths summing below float32's smallest normal number (a mesh ~1e-19 m
    across or smaller, or corners that round to one point), which no query would find."""
    big = np.abs(vertices).max(axis=1) > float(np.finfo(np.float32).max)
    if big.any():
        k = int(np.argmax(big))
        raise SceneError(f"{what}: vertex {k} {tuple(float(c) for c in vertices[k])} is beyond float32's range "
                         f"(mesh colliders are float32): use other units")
    tri = vertices.astype(np.float32)[faces]
    edges = tri[:, [1, 2, 0]] - tri
    tiny = np.finfo(np.float32).tiny
    collapsed = ~((edges * edges).sum(axis=(1, 2)) >= tiny)
    if collapsed.any():
        k = int(np.argmax(collapsed))
        apart = float(np.abs(vertices[faces[k]][[1, 2, 0]] - vertices[faces[k]]).max())
        raise SceneError(f"{what}: face {k} {tuple(int(i) for i in faces[k])} collapses in float32 (mesh colliders "
                         f"are float32): its corners are {apart:.3g} m apart, so its edges' squared lengths sum to "
                         f"below float32's smallest normal number ({tiny:.3g} m^2): scale the mesh up or use other "
                         f"units")


def _check_coincident_faces(vertices: np.ndarray, faces: np.ndarray, given: np.ndarray, what: str) -> None:
    """Refuses two faces on the same three corners (in float32, the mesh's precision; either winding): a
    double-sided sheet (a face and its reverse) has no inside the kernels can tell, and the closest of two
    coincident faces is either (about half the particles dropped onto such a sheet fell through it). ``faces``:
    the triangles (quads split in two), ``given``: the faces as given, named in the message."""
    corners = vertices.astype(np.float32)[faces].astype(np.float64)  # [T, 3 corners, xyz]
    order = np.lexsort((corners[..., 2], corners[..., 1], corners[..., 0]), axis=-1)  # each face's corners sorted
    key = np.take_along_axis(corners, order[..., None], axis=1).reshape(len(faces), 9)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    same = first[inverse.reshape(-1)]
    twice = same != np.arange(len(faces))
    if twice.any():
        k = int(np.argmax(twice))
        j = int(same[k])
        normal = [np.cross(c[1] - c[0], c[2] - c[0]) for c in (corners[j], corners[k])]
        how = "wound the other way: a double-sided sheet" if normal[0] @ normal[1] < 0 else "a face given twice"
        n = len(given)
        kk, jj = sorted((k % n, j % n), reverse=True)  # (a quad's second half is triangle n + q)
        raise SceneError(f"{what}: face {kk} {tuple(int(i) for i in given[kk])} lies on face {jj} "
                         f"{tuple(int(i) for i in given[jj])} ({how}): a one-sided surface has one face there, "
                         f"wound counter-clockwise seen from outside")


class MeshCollider(Shape):
    """A static triangle mesh (``wp.Mesh``); inside and outside by winding number, so the mesh need
    not be watertight. Faces are wound counter-clockwise seen from outside (outward normals).

    Args:
        vertices: [V, 3] positions [m]. faces: [F, 3] vertex indices (or [F, 4] quads, split in two).
    """

    kind = "mesh"
    _mesh_dtype = kernels.FaceGrid

    def __init__(self, vertices, faces, **options):
        if any(k in options and np.any(options[k]) for k in ("velocity", "angular_velocity")) or \
                options.get("motion") is not None:
            raise SceneError("mesh collider: meshes are static (no velocity, angular_velocity or motion)")
        super().__init__(**options)
        from .meshes import check_mesh, triangles
        vertices, faces = check_mesh(vertices, faces, self.label, isolated=False, manifold=False)
        self.vertices, self.faces = vertices, triangles(faces).astype(np.int32)  # quads split in two
        _check_float32_faces(self.vertices, self.faces, self.label)
        _check_coincident_faces(self.vertices, self.faces, faces, self.label)
        #: Every edge shared by exactly two faces wound opposite ways: the fused kernels then query the face grid
        #: alone (signs from pseudo-normals, the swept ray through the grid's cells), no BVH.
        self.closed = closed_mesh(self.faces)
        if self.closed:  # (the kernels that respond: two blocks of 256 threads an SM to three)
            self._max_registers = CLOSED_MESH_MAX_REGISTERS

    def _funcs(self):
        return kernels.make_terms("closed-mesh" if self.closed else "mesh", False, None)

    def _bind(self, system) -> None:
        super()._bind(system)
        # the SAH tree on every device (Warp builds it on the host; on CUDA its default is the faster-built,
        # slower-queried LBVH): the mesh is static, built once, and the CPU and the GPU then search the same
        # tree (the same closest face) where a query reaches beyond the face grid's band; with its solid-angle
        # data, so the sign where the closest point is on an edge or a corner is the winding number's (without
        # it, Warp's sign query falls back to a vote of three ray casts)
        dev = system.device
        self._mesh = wp.Mesh(points=wp.array(self.vertices, dtype=wp.vec3f, device=dev),
                             indices=wp.array(self.faces.reshape(-1), dtype=wp.int32, device=dev),
                             bvh_constructor="sah", support_winding_number=True)
        # the face grid answers the queries within its band (a particle on or near the surface, or far from
        # every face: an empty cell): a few faces a particle instead of a walk down the BVH
        tri = self.vertices.astype(np.float32)[self.faces]
        band = face_grid_band(tri) + float(np.float32(self.thickness))
        lower, cell, dims, buckets, start, faces = face_grid(tri, band)
        g = kernels.FaceGrid()
        g.mesh = self._mesh.id
        g.tri = wp.array(np.concatenate([tri.min(axis=1, keepdims=True), tri.max(axis=1, keepdims=True), tri],
                                        axis=1).reshape(-1, 3), dtype=wp.vec3f, device=dev)
        g.start = wp.array(start, dtype=wp.int32, device=dev)
        g.faces = wp.array(faces, dtype=wp.int32, device=dev)
        g.lower = wp.vec3f(*lower)
        g.inv_cell = wp.float32(1.0 / cell)
        g.dims = wp.vec3i(*dims)
        g.buckets = wp.int32(buckets)
        g.bucket_mult, g.bucket_shift = (wp.uint32(k) for k in bucket_hash(buckets, int(np.prod(dims))))
        g.band = wp.float32(band)
        g.corners = wp.array(listed_corners(tri, faces), dtype=wp.vec3f, device=dev)
        g.normals = wp.array(pseudo_normals(tri, self.faces) if self.closed else np.zeros((0, 3), np.float32),
                             dtype=wp.vec3f, device=dev)
        self._grid = g

    def _mesh_param(self):
        return self._grid

    def outline(self) -> list[ShapeOutline]:
        z = np.zeros(3)
        return [ShapeOutline("mesh", z, z.copy(), 0.0, float(self.thickness), z.copy(), z.copy(), None,
                             self.vertices.copy(), self.faces.copy())]


class SDFCollider(Shape):
    """A user signed distance: ``fn`` is a ``@wp.func (x, t) -> (distance [m], normal)`` in world
    space (distance < 0 inside, normal pointing out; it may depend on time). Its arguments may be
    ``typing.Any`` (the system's precision) or float32 types (cast). The surface is taken as still
    for friction (a moving SDF's velocity is not known)."""

    kind = "sdf"

    def __init__(self, fn, **options):
        if any(k in options and np.any(options[k]) for k in ("velocity", "angular_velocity")) or \
                options.get("motion") is not None:
            raise SceneError("sdf collider: the function's own time argument moves it (no velocity or motion)")
        super().__init__(**options)
        self.fn = _check_func(fn, f"{self.label}: function", 2)
        self.label = f"sdf:{fn.key}"

    def _funcs(self):
        return kernels.make_terms("sdf", False, None, _sdf_wrapper(self.fn))

    def _bind(self, system) -> None:
        vec_t, scalar_t = _sdf_written_for(self.fn) or (system.precision.vec3, system.precision.scalar)
        validate.argument_types(self.fn, [vec_t, scalar_t], f"{self.label}: function", system.precision)
        returned = validate.returned_types(self.fn, [vec_t, scalar_t])
        if returned is not None and not (len(returned) == 2 and getattr(returned[0], "_shape_", None) is None
                                         and getattr(returned[1], "_shape_", None) == (3,)):
            raise SceneError(f"{self.label}: function {self.fn.key!r} must return (distance, normal: vec3), it "
                             f"returns {validate.type_names(returned)}")
        self._precision = system.precision
        super()._bind(system)

    def singularity(self, x, v, t: float, dt: float) -> str | None:
        """The function's value where it gives no contact plane (a normal that is zero, NaN or inf, or
        a NaN distance) at the particle's last good position ``x`` or at ``x + v dt``, at ``t`` or ``t + dt``
        (the kernels make such a normal NaN: the particle touching it blows up), or None."""
        prec = getattr(self, "_precision", None)
        if prec is None:
            return None
        x, v = np.asarray(x, dtype=np.float64), np.asarray(v, dtype=np.float64)
        with np.errstate(all="ignore"):
            ahead = x + v * dt
        points = np.stack([x, ahead, x, ahead]).astype(prec.np_dtype)
        times = (t, t, t + dt, t + dt)
        probe = kernels.make_sdf_probe(_sdf_wrapper(self.fn))
        for k in range(2):  # (two launches: the function's time is one scalar a launch)
            pts = wp.array(points[2 * k:2 * k + 2], dtype=prec.vec3, device="cpu")
            d = wp.empty(2, dtype=prec.scalar, device="cpu")
            n = wp.empty(2, dtype=prec.vec3, device="cpu")
            typed_launch(probe, dim=2, inputs=[pts, prec.scalar(times[2 * k])], outputs=[d, n], device="cpu")
            d, n = d.numpy(), n.numpy().astype(np.float64)
            with np.errstate(all="ignore"):
                length = np.sqrt((n * n).sum(axis=1))
            bad = ~((length > 0.0) & np.isfinite(length)) | np.isnan(d)
            if bad.any():
                j = int(np.argmax(bad))
                at = ", ".join(f"{c:.6g}" for c in points[2 * k + j])
                normal = ", ".join(f"{c:.6g}" for c in n[j])
                return (f"{self.label} returned distance {float(d[j]):.6g} and normal "
                        f"({normal}) at x = ({at}) m, t = {times[2 * k + j]:.6g} s: a normal with no direction "
                        f"gives no contact plane; return a non-zero normal pointing out of the shape wherever "
                        f"particles can touch it (a smaller dt cannot help)")
        return None


#: (face, cell) pairs of a face grid at most: faces times this, plus the constant.
_GRID_PAIRS_PER_FACE = 64
_GRID_PAIRS_MIN = 1 << 20
#: A bucket a cell while the cells are at most this many times the pairs (plus the constant); else hashed.
_GRID_CELLS_PER_PAIR = 4
#: Hashed buckets: the power of two at least this many times the cells that list a face
_GRID_BUCKETS_PER_CELL = 2
#: The face grid's band and (first) cell width in mean edge lengths.
_GRID_BAND_EDGES = 0.125
_GRID_CELL_EDGES = 0.25


def face_grid_band(tri: np.ndarray) -> float:
    """The face grid's band for triangles ``tri`` [F, 3, 3] [m]: an eighth of their mean edge length (a query within
    it, a particle's step plus the contact distance, is the grid's; a longer one the BVH's)."""
    edges = np.linalg.norm(tri[:, [1, 2, 0]].astype(np.float64) - tri.astype(np.float64), axis=2)
    return float(np.float32(_GRID_BAND_EDGES * edges.mean()))


#: The face grid's hash of a cell's number into 2^k buckets: bucket = (number * HASH mod 2^32) >> (32 - k) (Knuth's
#: multiplicative hash: the golden ratio's fraction of 2^32)
_BUCKET_HASH = 2654435761


def bucket_hash(buckets: int, cells: int) -> tuple[int, int]:
    """The (multiplier, shift) that take a face grid's cell number to its bucket, (number * multiplier mod 2^32) >>
    shift: (1, 0) for one bucket a cell (``buckets == cells``), else (the hash, 32 - k) for 2^k buckets."""
    if buckets == cells:
        return 1, 0
    k = int(buckets).bit_length() - 1
    if buckets != 1 << k or not 1 <= k <= 31:
        raise ValueError(f"face grid: {buckets} hashed buckets (must be a power of two, 2 .. 2^31)")
    return _BUCKET_HASH, 32 - k


def face_grid(tri: np.ndarray, band: float):
    """A grid listing, in each cell, every face (but slivers) within ``band`` [m] of a point of the cell.

    Cells of width ``cell`` (a quarter of the mean edge length, grown until the face-cell pairs fit a budget) cover the
    triangles' bounding box grown by ``band``; a face is listed in every cell that its bounding box grown by
    ``band`` overlaps (any point within ``band`` of the face lies in that grown box, so its cell lists the
    face). Cells are numbered ``(iz * ny + iy) * nx + ix`` and listed by bucket: one bucket a cell (bucket = number)
    while the cells are few beside the pairs, else a multiplicative hash into 2^k buckets, at least twice the
    listed cells (:func:`bucket_hash`; cells sharing a bucket share its list; a query's bucket then costs a
    multiply and a shift, not an integer division).

    Args:
        tri: Triangles' corners [F, 3, 3] (float32 values) [m].
        band: [m] > 0.

    Returns:
        (lower [3] float32 [m], cell [m], dims (nx, ny, nz), buckets, start int32 [buckets + 1],
        faces int32 [start[-1]]): bucket b lists ``faces[start[b]:start[b + 1]]``, ascending.
    """
    tri = np.asarray(tri, dtype=np.float32)
    e0, e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], tri[:, 2] - tri[:, 1]
    listed = np.linalg.norm(np.cross(e0, e1), axis=1) / ((e0 * e0).sum(1) + (e1 * e1).sum(1) + (e2 * e2).sum(1)) \
        >= np.float32(1e-6)  # slivers left out, as Warp's queries skip them
    band32 = np.float32(1.01 * band)  # (a margin over float32's rounding of the queries' distances)
    lo = tri.min(axis=1) - band32  # each face's box grown by the band
    hi = tri.max(axis=1) + band32
    lower = (lo.min(axis=0) - band32).astype(np.float32)  # the grid's corner a band beyond the boxes
    extent = hi.max(axis=0).astype(np.float64) + float(band32) - lower
    edges = np.linalg.norm(tri[:, [1, 2, 0]].astype(np.float64) - tri.astype(np.float64), axis=2)
    cell = max(_GRID_CELL_EDGES * float(edges.mean()), 1e-30)
    budget = _GRID_PAIRS_PER_FACE * len(tri) + _GRID_PAIRS_MIN
    while True:
        inv = np.float32(1.0 / cell)
        dims = np.maximum(np.ceil(extent * float(inv)).astype(np.int64) + 1, 1)
        # the cells as the query finds them: int((p - lower) * inv_cell), in float32
        c_lo = np.floor((lo - lower) * inv).astype(np.int64).clip(0, dims - 1)
        c_hi = np.floor((hi - lower) * inv).astype(np.int64).clip(0, dims - 1)
        counts = np.where(listed, np.prod(c_hi - c_lo + 1, axis=1), 0)
        if int(counts.sum()) <= budget and int(np.prod(dims)) < 2**31:
            break
        cell *= 1.5
    total = int(counts.sum())
    face = np.repeat(np.arange(len(tri)), counts)
    rank = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    span = (c_hi - c_lo + 1)[face]
    ix = c_lo[face, 0] + rank % span[:, 0]
    iy = c_lo[face, 1] + (rank // span[:, 0]) % span[:, 1]
    iz = c_lo[face, 2] + rank // (span[:, 0] * span[:, 1])
    number = (iz * dims[1] + iy) * dims[0] + ix
    cells = int(np.prod(dims))
    dense = cells <= _GRID_CELLS_PER_PAIR * total + _GRID_PAIRS_MIN
    buckets = cells if dense else 1 << (max(int(np.ceil(_GRID_BUCKETS_PER_CELL * len(unique(number)))), 2) - 1
                                        ).bit_length()
    buckets = min(buckets, cells)  # (as many buckets as cells: one a cell)
    mult, shift = bucket_hash(buckets, cells)
    bucket = ((number.astype(np.uint64) * np.uint64(mult)) & np.uint64(0xFFFFFFFF)) >> np.uint64(shift)
    bucket = bucket.astype(np.int64)
    order = np.lexsort((face, bucket))
    start = np.zeros(buckets + 1, dtype=np.int64)
    np.cumsum(np.bincount(bucket, minlength=buckets), out=start[1:])
    return lower, cell, tuple(int(d) for d in dims), buckets, start.astype(np.int32), face[order].astype(np.int32)


def listed_corners(tri: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The corners of the faces a face grid lists, in the lists' order: float32 [3 len(faces), 3] (face
    ``faces[k]``'s corners at 3k .. 3k + 2), so a query reads them side by side, none waiting on a face's index.

    Args:
        tri: Triangles' corners [F, 3, 3] (float32 values) [m]. faces: The grid's lists (``face_grid``'s last).
    """
    return np.asarray(tri, dtype=np.float32)[np.asarray(faces, dtype=np.int64)].reshape(-1, 3)


def closed_mesh(faces: np.ndarray) -> bool:
    """Whether triangles ``faces`` [F, 3] close a surface: each directed edge once, and its reverse once (every
    edge shared by exactly two faces wound opposite ways)."""
    f = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1 if len(f) else 1
    key = directed[:, 0] * n + directed[:, 1]
    reverse = directed[:, 1] * n + directed[:, 0]
    distinct = unique(key)
    return bool(len(distinct) == len(key) and np.isin(reverse, distinct).all())


def pseudo_normals(tri: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Angle-weighted pseudo-normals (Baerentzen and Aanaes) of a closed mesh, six a face: its corners' (the
    sum over the faces at the corner of angle times unit normal), then its edges' ab, bc, ca (the sum of the
    two faces' unit normals); float32 [6 F, 3]. The sign of (p - closest) . pseudo-normal tells inside from
    outside wherever the closest point of a closed mesh lies.

    Args:
        tri: The faces' corners [F, 3, 3] [m]. faces: Vertex indices [F, 3] (a closed mesh).
    """
    t = np.asarray(tri, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area2 = np.linalg.norm(cross, axis=1, keepdims=True)
    unit = np.divide(cross, area2, out=np.zeros_like(cross), where=area2 > 0.0)
    angle = np.empty((len(f), 3))
    for k in range(3):  # (the three corners of every face at once)
        e1 = t[:, (k + 1) % 3] - t[:, k]
        e2 = t[:, (k + 2) % 3] - t[:, k]
        cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1),
                                                          1e-300)
        angle[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    vertex = np.zeros((int(f.max()) + 1, 3))
    np.add.at(vertex, f.reshape(-1), (angle[:, :, None] * unit[:, None, :]).reshape(-1, 3))
    n = len(vertex)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])  # edge e of face i at e * F + i
    undirected = np.sort(directed, axis=1)
    _, edge, = np.unique(undirected[:, 0] * n + undirected[:, 1], return_inverse=True)
    edge_sum = np.zeros((edge.max() + 1, 3))
    np.add.at(edge_sum, edge, np.tile(unit, (3, 1)))
    edges = edge_sum[edge].reshape(3, len(f), 3).transpose(1, 0, 2)  # [F, 3 (ab, bc, ca), 3]
    out = np.concatenate([vertex[f], edges], axis=1)  # [F, 6, 3]
    return out.reshape(-1, 3).astype(np.float32)


_WRAPPERS: dict = {}


def _sdf_written_for(fn) -> tuple | None:
    """The (vec3, scalar) types a user SDF function was annotated with, or None for ``typing.Any``."""
    x_type = fn.input_types.get("x", next(iter(fn.input_types.values())))
    if x_type is typing.Any:
        return None
    if x_type in (wp.vec3f, wp.vec3d):
        return (wp.vec3f, wp.float32) if x_type is wp.vec3f else (wp.vec3d, wp.float64)
    raise SceneError(f"sdf function {fn.key!r} must take (x: vec3, t: float) or typing.Any arguments, got {x_type}")


def _sdf_wrapper(fn):
    """The user's SDF as a generic ``(x, t) -> (d, n)`` (casting for a float32-typed function)."""
    if fn in _WRAPPERS:
        return _WRAPPERS[fn]
    written = _sdf_written_for(fn)
    if written is None:
        wrapped = fn
    else:
        vec_t, scalar_t = written

        @wp.func
        def wrapped(x: typing.Any, t: typing.Any):
            d, n = fn(vec_t(x), scalar_t(t))
            return type(t)(d), type(x)(n)  # (back in the system's types: float32's d was a float64 system's error)
    _WRAPPERS[fn] = wrapped
    return wrapped
