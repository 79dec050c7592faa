"""Scene files in TOML: particles, cloth grids, springs, forces, planes, nails and run settings.

    scene = load_scene("examples/scenes/cloth.toml")
    system = scene.builder(seed=0).build(device="cpu")

The format is documented in docs/scene-format.md. Every error is a :class:`SceneError` naming the
file and the key at fault, e.g. ``cloth.toml: [[springs]][2].stiffness must be >= 0``; tables of
an array (``[[springs]]``) are counted from 0.
"""

from __future__ import annotations

import difflib
import inspect
import tomllib
from pathlib import Path

import numpy as np

from . import validate
from .builder import Builder
from .colliders import Planes
from .errors import SceneError
from .forces import Attractor, Drag, Gravity, Vortex, Wind
from .scenes import Scene

__all__ = ["load_scene", "parse_scene"]

_TOP_KEYS = ("scene", "particles", "grids", "meshes", "springs", "forces", "planes", "colliders", "nails")
_SCENE_KEYS = ("name", "description", "solver", "rtol", "atol", "dt", "duration", "steps", "every", "seed", "body")
_SOLVER_KEYS = ("rtol", "atol")  # options of the scene's solver, passed to make_solver
_GRID_NAILS = ("none", "first-row", "last-row", "corners", "first-corners")
_INT64_MIN = int(np.iinfo(np.int64).min)


class _Table:
    """A TOML table with its place in the file, and typed, checked getters that name the key."""

    def __init__(self, data, where: str, file: str):
        self.file, self.where = file, where
        if not isinstance(data, dict):
            self.fail("must be a table", key=None)
        self.data = data

    def fail(self, message: str, key: str | None = None):
        """Raises SceneError: ``<file>: <where>.<key> <message>``."""
        at = ".".join(part for part in (self.where, key) if part)
        raise SceneError(f"{self.file}: {at} {message}" if at else f"{self.file}: {message}")

    def check_keys(self, allowed) -> None:
        for key in self.data:
            if key not in allowed:
                near = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else f" (allowed: {', '.join(allowed)})"
                self.fail(f"is not a known key{hint}", key)

    def has(self, key: str) -> bool:
        return key in self.data

    def required(self, key: str):
        """The value of a key that must be present."""
        if key not in self.data:
            self.fail("is required", key)
        return self.data[key]

    def name(self, key: str | None) -> str:
        """``<file>: <where>.<key>``: the key in messages."""
        at = ".".join(part for part in (self.where, key) if part)
        return f"{self.file}: {at}" if at else self.file

    def _value(self, key: str, default):
        """The key's value, the default when absent, or SceneError when it is required."""
        if key not in self.data:
            if default is None:
                self.fail("is required", key)
            return None
        return self.data[key]

    def number(self, key: str, default=None, *, minimum=None, positive=False, maximum=None) -> float:
        value = self._value(key, default)
        if value is None:
            return default
        if positive:
            return validate.positive(value, self.name(key))
        return validate.scalar(value, self.name(key), minimum, maximum)

    def integer(self, key: str, default=None, *, minimum=None) -> int:
        value = self._value(key, default)
        if value is None:
            return default
        return validate.count(value, self.name(key), minimum=_INT64_MIN if minimum is None else minimum)

    def boolean(self, key: str, default: bool) -> bool:
        return validate.boolean(self.data.get(key, default), self.name(key))

    def string(self, key: str, default=None, choices=None) -> str:
        value = self._value(key, default)
        if value is None:
            return default
        if not isinstance(value, str):
            self.fail(f"must be a string, got {validate.short(value)}", key)
        if choices is not None and value not in choices:
            self.fail(f"must be one of {', '.join(map(repr, choices))}, got {validate.short(value)}", key)
        return value

    def vec3(self, key: str, default=None, *, nonzero: bool = False) -> np.ndarray:
        value = self._value(key, default)
        if value is None:
            return np.asarray(default, dtype=np.float64)
        return validate.vec3(value, self.name(key), nonzero=nonzero)

    def vec3s(self, key: str) -> np.ndarray:
        a = validate.vec3s(self.required(key), None, self.name(key))
        if len(a) == 0:
            self.fail("must not be empty", key)
        return a

    def numbers(self, key: str, *, minimum=None, positive=False) -> np.ndarray:
        """A number or a list of numbers, as a 1-D array; the first offending value gets the
        message a single number would."""
        a, what = validate.reals(self.required(key), None, self.name(key)), self.name(key)
        for bad, check in ((~np.isfinite(a), validate.finite), (a <= 0 if positive else None, validate.positive),
                           (a < minimum if minimum is not None else None, lambda x, w: validate.scalar(x, w, minimum))):
            if bad is not None and bad.any():
                check(float(a[np.argmax(bad)]), what)
        return a

    def indices(self, key: str) -> np.ndarray:
        """An integer or a list of integers, as a 1-D int64 array."""
        value = self.required(key)
        idx = validate.indices(value, self.name(key))
        if isinstance(value, list) and any(isinstance(v, list) for v in value):  # (indices() flattens nesting)
            self.fail(f"must be an integer or a list of integers, got {validate.short(value)}", key)
        if idx.size == 0:
            self.fail("must be an integer or a non-empty list of integers, got []", key)
        return idx

    def table(self, key: str) -> "_Table":
        return _Table(self.required(key), f"{self.where}.{key}" if self.where else key, self.file)


def _tables(root: _Table, key: str) -> list[_Table]:
    if key not in root.data:
        return []
    value = root.data[key]
    if not isinstance(value, list):
        root.fail(f"must be an array of tables: write [[{key}]]", key)
    return [_Table(item, f"[[{key}]][{k}]", root.file) for k, item in enumerate(value)]


class _Blocks:
    """Named blocks of particles: name -> (first index, count, grid shape or None, the particle of each
    block index or None: first + index)."""

    def __init__(self):
        self.by_name: dict[str, tuple[int, int, tuple | None, np.ndarray | None]] = {}

    def add(self, t: _Table, first: int, count: int, shape=None, particles=None) -> None:
        if t.has("name"):
            name = t.string("name")
            if name in self.by_name:
                t.fail(f"{name!r} is already the name of another block", "name")
            self.by_name[name] = (first, count, shape, particles)

    def resolve(self, t: _Table, key: str, builder: Builder) -> np.ndarray:
        """Global particle indices for ``key`` (relative to block ``of`` when given), range-checked."""
        idx = t.indices(key)
        if t.has("of"):
            name = t.string("of")
            if name not in self.by_name:
                t.fail(f"names no particle block (known: {', '.join(self.by_name) or 'none'})", "of")
            first, count, _, particles = self.by_name[name]
            bad = (idx < 0) | (idx >= count)
            if bad.any():
                t.fail(f"index {idx[np.argmax(bad)]} is outside block {name!r} of {count} "
                       + ("particles" if particles is None else "vertices"), key)
            return idx + first if particles is None else particles[idx]
        bad = (idx < 0) | (idx >= builder.particle_count)
        if bad.any():
            t.fail(f"particle {idx[np.argmax(bad)]} does not exist (the scene has {builder.particle_count} "
                   f"particles)", key)
        return idx


def _uniform(box: _Table, rng, count: int) -> np.ndarray:
    """``count`` vectors drawn uniformly in the box of the table's ``low`` and ``high`` (each >= low)."""
    low, high = box.vec3("low"), box.vec3("high")
    if (high < low).any():
        box.fail("must be >= low in every component", "high")
    return low + rng.random((count, 3)) * (high - low)


def _add_particles(b: Builder, t: _Table, rng, blocks: _Blocks) -> None:
    t.check_keys(("name", "positions", "position", "line", "random", "velocities", "velocity",
                  "random_velocity", "mass", "masses", "nail", "chain"))
    shapes = [k for k in ("positions", "position", "line", "random") if t.has(k)]
    if len(shapes) != 1:
        t.fail("needs exactly one of positions, position, line or random" +
               (f" (got {', '.join(shapes)})" if shapes else ""))
    if t.has("positions"):
        x = t.vec3s("positions")
    elif t.has("position"):
        x = t.vec3("position")[None, :]
    elif t.has("line"):
        line = t.table("line")
        line.check_keys(("start", "end", "count"))
        count = line.integer("count", minimum=2)
        validate.memory(f"{line.name('count')} = {count:,}", b.particle_count + count, b.spring_count)
        x = np.linspace(line.vec3("start"), line.vec3("end"), count)
    else:
        box = t.table("random")
        box.check_keys(("count", "low", "high"))
        count = box.integer("count", minimum=1)
        validate.memory(f"{box.name('count')} = {count:,}", b.particle_count + count, b.spring_count)
        x = _uniform(box, rng, count)
    n = len(x)
    if sum(t.has(k) for k in ("velocities", "velocity", "random_velocity")) > 1:
        t.fail("takes one of velocities, velocity or random_velocity")
    v = np.zeros((n, 3))
    if t.has("velocities"):
        v = t.vec3s("velocities")
        if len(v) != n:
            t.fail(f"has {len(v)} velocities for {n} particles", "velocities")
    elif t.has("velocity"):
        v = np.broadcast_to(t.vec3("velocity"), (n, 3))
    elif t.has("random_velocity"):
        rv = t.table("random_velocity")
        rv.check_keys(("low", "high"))
        v = _uniform(rv, rng, n)
    if t.has("mass") and t.has("masses"):
        t.fail("takes mass or masses, not both")
    if t.has("masses"):
        m = t.numbers("masses", positive=True)
        if len(m) != n:
            t.fail(f"has {len(m)} masses for {n} particles", "masses")
    else:
        m = t.number("mass", 1.0, positive=True)
    first = b.particle_count
    idx = b.add_particles(x, v, m)
    blocks.add(t, first, n)
    if t.has("nail"):
        if t.data["nail"] is True:
            b.nail(idx)
        elif t.data["nail"] is not False:  # a list of indices (a string or a float is refused there)
            local = t.indices("nail")
            bad = (local < 0) | (local >= n)
            if bad.any():
                t.fail(f"index {local[np.argmax(bad)]} is outside this block of {n} particles", "nail")
            b.nail(idx[local])
    if t.has("chain"):
        c = t.table("chain")
        c.check_keys(("stiffness", "damping", "bend_stiffness", "bend_damping"))
        if n < 2:
            c.fail("needs at least 2 particles")
        b.add_springs(idx[:-1], idx[1:], c.number("stiffness", minimum=0.0), c.number("damping", 0.0, minimum=0.0))
        if c.has("bend_damping") and not c.has("bend_stiffness"):  # (it was dropped, in silence)
            c.fail("applies to the angle springs: give bend_stiffness", "bend_damping")
        if c.has("bend_stiffness") and n < 3:  # (it was dropped, in silence)
            c.fail(f"needs at least 3 particles (an angle spring at each inner one), the block has {n}", "bend_stiffness")
        if c.has("bend_stiffness"):
            b.add_angle_springs(idx[:-2], idx[1:-1], idx[2:], c.number("bend_stiffness", minimum=0.0),
                                c.number("bend_damping", 0.0, minimum=0.0))


def _add_grid(b: Builder, t: _Table, blocks: _Blocks) -> None:
    t.check_keys(("name", "nx", "ny", "spacing", "origin", "plane", "mass", "stiffness", "damping", "shear",
                  "bend", "shear_stiffness", "bend_stiffness", "nail"))
    nx, ny = t.integer("nx", minimum=2), t.integer("ny", minimum=2)
    first = b.particle_count
    options = {}
    for key in ("shear_stiffness", "bend_stiffness"):
        if t.has(key):
            options[key] = t.number(key, minimum=0.0)
    grid = b.add_cloth_grid(nx, ny, t.number("spacing", positive=True), origin=t.vec3("origin", (0, 0, 0)),
                            mass=t.number("mass", 0.01, positive=True), stiffness=t.number("stiffness", 1000.0, minimum=0.0),
                            damping=t.number("damping", 0.1, minimum=0.0), shear=t.boolean("shear", True),
                            bend=t.boolean("bend", True), plane=t.string("plane", "xz", ("xz", "xy", "yz")), **options)
    blocks.add(t, first, nx * ny, (ny, nx))
    if not t.has("nail"):
        return
    value = t.data["nail"]
    if isinstance(value, str):
        which = t.string("nail", choices=_GRID_NAILS)
        pick = {"none": [], "first-row": grid[0], "last-row": grid[-1],
                "corners": [grid[0, 0], grid[0, -1], grid[-1, 0], grid[-1, -1]],
                "first-corners": [grid[0, 0], grid[0, -1]]}[which]
        if len(pick):
            b.nail(np.asarray(pick))
        return
    if not isinstance(value, list):
        t.fail(f"must be one of {', '.join(map(repr, _GRID_NAILS))} or a list of [row, column] pairs", "nail")
    rc = validate.indices(value, f"{t.name('nail')} [row, column] pairs", shape=(-1, 2))
    bad = (rc[:, 0] < 0) | (rc[:, 0] >= ny) | (rc[:, 1] < 0) | (rc[:, 1] >= nx)
    if bad.any():
        t.fail(f"[row, column] {rc[np.argmax(bad)].tolist()} is outside the {ny} x {nx} grid", "nail")
    b.nail(grid[rc[:, 0], rc[:, 1]])


def _add_springs(b: Builder, t: _Table, blocks: _Blocks) -> None:
    t.check_keys(("i", "j", "of", "stiffness", "damping", "rest_length"))
    i, j = blocks.resolve(t, "i", b), blocks.resolve(t, "j", b)
    if len(i) != len(j):
        t.fail(f"has {len(i)} indices in i and {len(j)} in j")
    same = i == j
    if same.any():
        t.fail(f"joins particle {i[np.argmax(same)]} to itself", "j")
    if not t.has("stiffness"):
        t.fail("is required", "stiffness")
    ks = t.numbers("stiffness", minimum=0.0)
    kd = t.numbers("damping", minimum=0.0) if t.has("damping") else 0.0
    rest = t.numbers("rest_length", minimum=0.0) if t.has("rest_length") else None
    for key, value in (("stiffness", ks), ("damping", kd), ("rest_length", rest)):
        if value is not None and np.ndim(value) and len(value) not in (1, len(i)):
            t.fail(f"has {len(value)} values for {len(i)} spring{'' if len(i) == 1 else 's'}", key)
    b.add_springs(i, j, ks if np.size(ks) > 1 else float(np.ravel(ks)[0]),
                  kd if np.size(kd) > 1 else float(np.ravel(kd)[0]), rest)


def _add_force(b: Builder, t: _Table) -> None:
    kind = t.string("type", choices=("gravity", "drag", "wind", "attractor", "vortex"))
    if kind == "gravity":
        t.check_keys(("type", "g"))
        b.add_force(Gravity(t.vec3("g", (0.0, -9.81, 0.0))))
    elif kind == "drag":
        t.check_keys(("type", "k"))
        b.add_force(Drag(t.number("k", minimum=0.0)))
    elif kind == "wind":
        t.check_keys(("type", "velocity", "coefficient"))
        b.add_force(Wind(t.vec3("velocity"), t.number("coefficient", 1.0, minimum=0.0)))
    elif kind == "attractor":
        t.check_keys(("type", "center", "strength", "softening"))
        b.add_force(Attractor(t.vec3("center"), t.number("strength"), t.number("softening", 0.05, minimum=0.0)))
    else:
        t.check_keys(("type", "center", "axis", "strength", "softening"))
        axis = t.vec3("axis", (0.0, 1.0, 0.0), nonzero=True)
        b.add_force(Vortex(t.vec3("center"), axis, t.number("strength", 1.0),
                           t.number("softening", 0.05, minimum=0.0)))


def _add_plane(b: Builder, t: _Table) -> None:
    t.check_keys(("point", "normal", "restitution", "friction"))
    normal = t.vec3("normal", nonzero=True)
    if not hasattr(b, "add_plane"):
        t.fail("needs Builder.add_plane, which this version of particledyn lacks")
    b.add_plane(t.vec3("point", (0.0, 0.0, 0.0)), normal, t.number("restitution", 0.5, minimum=0.0, maximum=1.0),
                t.number("friction", 0.0, minimum=0.0))


def _mesh_file(t: _Table, base: Path) -> Path:
    """A table's ``file``, relative to the scene file's folder (an empty name was that folder)."""
    name = t.string("file")
    if not name.strip():
        t.fail(f"must name a mesh file, got {name!r}", "file")
    return base / name


def _add_mesh(b: Builder, t: _Table, blocks: _Blocks, base: Path) -> None:
    """A [[meshes]] table: a cloth from an OBJ / PLY file (relative to the scene file's folder)."""
    t.check_keys(("name", "file", "origin", "scale", "density", "stiffness", "damping", "bend_stiffness",
                  "shear_stiffness", "weld"))
    from .meshes import load_mesh

    vertices, faces = load_mesh(_mesh_file(t, base))
    vertices = vertices * t.number("scale", 1.0, positive=True) + t.vec3("origin", (0.0, 0.0, 0.0))
    options = {key: t.number(key, minimum=0.0) for key in ("bend_stiffness", "shear_stiffness", "weld") if t.has(key)}
    first = b.particle_count
    idx = b.add_cloth_mesh(vertices, faces, density=t.number("density", 0.1, positive=True),
                           stiffness=t.number("stiffness", 1000.0, minimum=0.0),
                           damping=t.number("damping", 0.1, minimum=0.0), **options)
    # (vertex k of the file is block index k: with weld, merged vertices share a particle)
    blocks.add(t, first, len(idx), particles=idx if "weld" in options else None)


_COLLIDER_KEYS = {"sphere": ("center", "radius"), "box": ("center", "half_extents"), "capsule": ("a", "b", "radius"),
                  "mesh": ("file", "origin", "scale")}


def _add_collider(b: Builder, t: _Table, base: Path) -> None:
    """A [[colliders]] table: a sphere, box, capsule or mesh file, with its contact options."""
    kind = t.string("type", choices=tuple(_COLLIDER_KEYS))
    moving = ("velocity", "angular_velocity") if kind != "mesh" else ()
    t.check_keys(("type", "restitution", "friction", "thickness") + _COLLIDER_KEYS[kind] + moving)
    options = {"restitution": t.number("restitution", 0.5, minimum=0.0, maximum=1.0),
               "friction": t.number("friction", 0.0, minimum=0.0), "thickness": t.number("thickness", 0.0, minimum=0.0)}
    for key in moving:
        if t.has(key):
            options[key] = t.vec3(key)
    if kind == "sphere":
        b.add_sphere(t.vec3("center"), t.number("radius", positive=True), **options)
    elif kind == "box":
        b.add_box(t.vec3("center"), t.vec3("half_extents"), **options)
    elif kind == "capsule":
        b.add_capsule(t.vec3("a"), t.vec3("b"), t.number("radius", positive=True), **options)
    else:
        from .meshes import load_mesh

        vertices, faces = load_mesh(_mesh_file(t, base))
        vertices = vertices * t.number("scale", 1.0, positive=True) + t.vec3("origin", (0.0, 0.0, 0.0))
        b.add_mesh_collider(vertices, faces, **options)


class _FileBuilder(Builder):
    """The Builder of a scene file: an error of ``build`` (a value the precision cannot hold, a scene too far
    from the origin) gets the file and the table that made the item it names in front."""

    def __init__(self, file: str):
        super().__init__()
        self._file = file
        #: (table, counts before, counts after) of each table added: (particles, springs, angle springs)
        #: and the force and collider objects it added or extended.
        self._origins: list[tuple[_Table, tuple, tuple, list]] = []

    def _counts(self) -> tuple:
        return self.particle_count, self.spring_count, sum(len(e) for e, *_ in self._angle)

    def _add(self, t: _Table, fn, *args) -> None:
        before, parts = self._counts(), self._forces + self._colliders
        _guard(t, fn, *args)
        grown = [p for p in self._forces + self._colliders if all(p is not q for q in parts)]
        if t.where.startswith("[[planes]]"):  # (every plane is in the one Planes collider)
            grown += [c for c in self._colliders if isinstance(c, Planes)]
        self._origins.append((t, before, self._counts(), grown))

    def _origin(self, error: SceneError) -> str | None:
        """Where in the file the item that ``error`` names came from (``[[grids]][0]``), or None."""
        item, part = getattr(error, "item", None), getattr(error, "part", None)
        if item is not None:
            slot = {"particle": 0, "spring": 1, "angle spring": 2}.get(item[0])
            if slot is None:
                return None
            found = [f"{t.where} (the table's {item[0]} {item[1] - before[slot]})"
                     for t, before, after, _ in self._origins if before[slot] <= item[1] < after[slot]]
        elif part is not None:
            found = [t.where for t, _, _, grown in self._origins if any(p is part for p in grown)]
        else:
            return None
        if len(found) > 1:  # (planes from several tables: the table array, "[[planes]]")
            return found[0][:found[0].index("]]") + 2] if "]]" in found[0] else None
        return found[0] if found else None

    def build(self, device="cpu", precision="float32"):
        try:
            return super().build(device, precision)
        except SceneError as e:
            text = str(e)
            if text.startswith(f"{self._file}: "):
                raise
            where = self._origin(e)
            raise SceneError(f"{self._file}: {where}: {text}" if where else f"{self._file}: {text}") from None


def _build(root: _Table, seed: int, base: Path = Path(".")) -> Builder:
    """A Builder holding the file's scene; particles first, then grids, then everything that refers to them."""
    b = _FileBuilder(root.file)
    rng = np.random.default_rng(seed)
    blocks = _Blocks()
    for t in _tables(root, "particles"):
        b._add(t, _add_particles, b, t, rng, blocks)
    for t in _tables(root, "grids"):
        b._add(t, _add_grid, b, t, blocks)
    for t in _tables(root, "meshes"):
        b._add(t, _add_mesh, b, t, blocks, base)
    if b.particle_count == 0:
        root.fail("the scene has no particles: add a [[particles]], [[grids]] or [[meshes]] table")
    for t in _tables(root, "springs"):
        b._add(t, _add_springs, b, t, blocks)
    for t in _tables(root, "nails"):
        t.check_keys(("i", "of"))
        b._add(t, lambda: b.nail(blocks.resolve(t, "i", b)))
    for t in _tables(root, "forces"):
        b._add(t, _add_force, b, t)
    for t in _tables(root, "planes"):
        b._add(t, _add_plane, b, t)
    for t in _tables(root, "colliders"):
        b._add(t, _add_collider, b, t, base)
    return b


def _guard(t: _Table, fn, *args) -> None:
    """Runs ``fn``; a SceneError from the builder or a force gets the file and table in front."""
    try:
        fn(*args)
    except SceneError as e:
        text = str(e)
        if text.startswith(f"{t.file}: "):
            raise
        raise SceneError(f"{t.file}: {t.where}: {text}") from None


def _solver_options(meta: _Table, solver: str) -> dict:
    """The [scene] table's options of its solver (rtol, atol), checked by making the solver once."""
    from .solvers import SOLVERS, make_solver

    cls = SOLVERS[solver.strip().lower().replace("_", "-")]
    takes = [name for name, c in SOLVERS.items() if "rtol" in inspect.signature(c).parameters]
    options = {}
    for key in _SOLVER_KEYS:
        if meta.has(key):
            if key not in inspect.signature(cls).parameters:
                meta.fail(f"does not apply to solver {solver!r} (rtol and atol are the tolerances of the "
                          f"adaptive solvers: {', '.join(takes)})", key)
            options[key] = meta.number(key, minimum=0.0)
    if options:
        _guard(meta, lambda: make_solver(solver, **options))
    return options


def parse_scene(data: dict, file: str = "<scene>", base=None) -> Scene:
    """Returns the :class:`Scene` described by parsed TOML ``data``; ``file`` names it in errors;
    mesh files are found relative to the folder ``base`` (the current folder if None)."""
    base = Path(".") if base is None else Path(base)
    root = _Table(data, "", file)
    if "sweep" in data:  # (the unknown key's hint was "did you mean 'scene'?")
        root.fail(f"[sweep] makes this a sweep file: run it with particledyn sweep {file}")
    root.check_keys(_TOP_KEYS)
    meta = _Table(data.get("scene", {}), "[scene]", file)
    meta.check_keys(_SCENE_KEYS)
    stem = Path(file).stem
    spelt = meta.string("solver", "verlet")
    from .solvers import SOLVERS

    solver = spelt.strip().lower().replace("_", "-")  # the CLI name ("Verlet" as spelt found no batched form)
    if solver not in SOLVERS:
        meta.fail(f"names no solver (choose from: {', '.join(SOLVERS)}), got {spelt!r}", "solver")
    options = _solver_options(meta, solver)
    if meta.has("duration") and meta.has("steps"):
        meta.fail("takes duration or steps, not both")
    seed = meta.integer("seed", 0, minimum=0)
    body = validate.entity_name(meta.string("body", "body"), meta.name("body"))
    _build(root, seed, base)  # validate the whole file now, so errors surface at load time
    scene = Scene(
        name=meta.string("name", stem),
        description=meta.string("description", f"scene file {Path(file).name}"),
        build=lambda size, seed: _build(root, seed, base),
        solver=solver,
        solver_options=options,
        dt=meta.number("dt", 1.0e-3, positive=True),
        duration=meta.number("duration", 2.0, positive=True),
        steps=meta.integer("steps", minimum=1) if meta.has("steps") else None,
        every=meta.integer("every", minimum=1) if meta.has("every") else None,
        seed=seed,
        body=body,
        size=1,
        sized=False,
        source=str(file),
    )
    if meta.has("seed") and not scene.has_randomness():  # (it changed nothing, in silence)
        meta.fail(f"is {seed}, but the scene has no random tables (random, random_velocity): the seed changes "
                  "nothing", "seed")
    return scene


#: The largest scene file read [bytes] (more is refused, never read on).
MAX_SCENE_BYTES = 64 * 2**20


def load_scene(path) -> Scene:
    """Reads a TOML scene file; raises SceneError naming the file and the key at fault."""
    path = Path(validate.path(path, "load_scene: path"))  # ("" read the current folder; 5 was a TypeError)
    name = path.name
    try:
        chunks, size = [], 0
        with open(path, "rb") as fh:  # in chunks, up to MAX_SCENE_BYTES (/dev/zero would fill the memory)
            while chunk := fh.read(1 << 16):
                size += len(chunk)
                if size > MAX_SCENE_BYTES:
                    raise SceneError(f"{path}: the scene file is larger than {MAX_SCENE_BYTES // 2**20} MiB (a "
                                     f"scene file is text; large point sets belong in a [[meshes]] file)")
                chunks.append(chunk)
        text = b"".join(chunks).decode("utf-8-sig")  # (-sig: a byte-order mark is no text; TOML saw "Invalid statement")
    except FileNotFoundError:
        raise SceneError(f"{path}: no such scene file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: cannot read the scene file ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{name}: invalid TOML: {e}") from None
    return parse_scene(data, name, path.parent)
