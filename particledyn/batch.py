"""Batches of independent worlds: one template scene, many worlds, one launch per kernel for all.

A :class:`Batch` builds a scene once (its topology, rest lengths and nails stored once) and steps
``worlds`` copies of it, each with its own state, clock, watchdog and the parameters that vary:

========================  ==============================  =====================================
``vary`` key              shape                           what it sets in world w
========================  ==============================  =====================================
``gravity``               (N, 3), or (N,) the y part      the Gravity force's g [m/s^2]
``stiffness_scale``       (N,)                            every spring's ks times the value
``stiffness_scale.FAM``   (N,)                            the ks of spring family FAM (cloth
                                                          grids: structural, shear, bend)
``damping_scale[.FAM]``   (N,)                            the springs' kd likewise
``mass_scale``            (N,)                            every particle's mass times the value
``drag``                  (N,)                            the Drag force's k [N s/m]
``restitution``           (N,)                            every plane's restitution
``friction``              (N,)                            every plane's friction coefficient
``x0``, ``v0``            (N, P, 3)                       the initial positions, velocities
``dt``                    (N,)                            the time step [s] (``run(dt=None)``)
========================  ==============================  =====================================

How it is fast and exact: the state is stored as 2-D arrays [worlds, particles]; thread (w, i) of
a batched kernel takes world w's rows (1-D views) and calls the same generated force, contact and
response functions as a system run alone (particledyn.fused), so world w gives exactly the bits
of the same scene run alone (``batch.world_builder(w)``). A varied parameter becomes a 2-D array
read by row w (``F.ks[w]``); one that does not vary stays the template's array, costing no memory
per world and no load per particle (chosen when the code is generated). No float atomics.

Per-world life: a world that blows up is frozen at its last good state and reported
(:meth:`Batch.blown_up`, :meth:`Batch.failure`); the others go on. :meth:`Batch.reset` puts the
worlds of a mask back to their initial state. :meth:`Batch.set` updates a varied parameter between
runs (derived values such as inverse masses recomputed).

Sharding: ``devices=[...]`` splits the worlds into contiguous blocks, one per entry (Warp has one
CPU device: ``["cpu", "cpu"]`` is two shards on it); ``engine="ray"`` puts each shard in a
long-lived Ray actor (particledyn.batch_ray). Heterogeneous worlds (different templates) are a
list of batches.
"""

from __future__ import annotations

import copy

import numpy as np
import warp as wp

from . import validate
from .errors import InstabilityError, SceneError
from .fused import Composition, annotation, generate, row_fields
from .kernels import batch as kernels
from .kernels.modules import one_module
from .kernels.solvers import cg as cg_kernels
from .kernels.modules import typed_launch
from .solvers.embedded import StepControl
from .watchdog import singular_field

__all__ = ["Batch", "VARY_KEYS", "parse_vary"]

#: The keys of ``vary`` (the spring scales also take ``.FAMILY``).
VARY_KEYS = ("gravity", "stiffness_scale", "damping_scale", "mass_scale", "drag", "restitution", "friction",
             "x0", "v0", "dt")

#: The solvers a batch steps (their CLI names).
BATCH_SOLVERS = ("symplectic-euler", "verlet", "euler", "midpoint", "rk4", "rk45", "dop853", "implicit-euler")

#: The explicit Runge-Kutta methods' (c_j, a_{j+1,j}, w_j, divisor of hb), as their solo fused steps.
_RUNGE_KUTTA = {
    "euler": ((0.0,), (), (1.0,), 1.0),
    "midpoint": ((0.0, 0.5), (0.5,), (0.0, 1.0), 1.0),
    "rk4": ((0.0, 0.5, 0.5, 1.0), (0.5, 0.5, 1.0), (1.0, 2.0, 2.0, 1.0), 6.0),
}

_STATE_ARGS = {
    "particle": "i, x, v, xi, vi, m, t",
    "contact": "i, xi, vi, f, inv_m, free",
    "respond": "i, x0, v0, a0, xi, vi, free, dt",
    "scatter": "e, x, v, t, f",
}


# --- vary: validation ---------------------------------------------------------------------------

#: The per-world tables' names in range errors.
_ROW_NAMES = {"ks": "spring stiffness", "kd": "spring damping", "params": "spring parameters", "g": "gravity",
              "k": "drag", "restitution": "restitution", "friction": "friction"}


def parse_vary(vary: dict | None, worlds: int, builder) -> dict:
    """``vary`` checked and as float64 arrays of the documented shapes; SceneError naming the key."""
    out = {}
    if vary is None:
        return out
    if not isinstance(vary, dict):
        raise SceneError(f"vary must be a dict of parameter name -> per-world values, got {type(vary).__name__}")
    families = builder.spring_families()
    n = builder.particle_count
    for key, values in vary.items():
        base, _, family = str(key).partition(".")
        if base not in VARY_KEYS:
            raise SceneError(f"vary: unknown parameter {key!r} (known: {', '.join(VARY_KEYS)})")
        if family and base not in ("stiffness_scale", "damping_scale"):
            raise SceneError(f"vary {key!r}: only stiffness_scale and damping_scale take a spring family")
        if family and family not in families:
            known = ", ".join(sorted(families)) or "none: the scene has no named spring families"
            raise SceneError(f"vary {key!r}: the scene has no spring family {family!r} (families: {known})")
        # ints or floats: a bool, a complex number, a string or an object is refused (never coerced); a long
        # double float64 cannot hold and a masked entry are named as such
        a = validate.state_values(values, f"vary {key!r}: values", "numbers")
        if base == "gravity" and a.ndim == 1:  # the y part: x and z stay the template's (they were set to 0)
            from .forces import Gravity

            g = next((f.g for f in builder._forces if isinstance(f, Gravity)), np.zeros(3))
            a = np.stack([np.full_like(a, g[0]), a, np.full_like(a, g[2])], axis=1)
        shape = {"gravity": (worlds, 3), "x0": (worlds, n, 3), "v0": (worlds, n, 3)}.get(base, (worlds,))
        if a.shape != shape:
            raise SceneError(f"vary {key!r} has shape {a.shape}; {worlds} worlds need shape {shape}")
        bad = ~np.isfinite(a).reshape(worlds, -1).all(axis=1)
        if base in ("stiffness_scale", "damping_scale", "drag", "friction"):
            bad |= a < 0
            need = "finite and >= 0"
        elif base in ("mass_scale", "dt"):
            bad |= ~(a > 0)
            need = "finite and > 0"
        elif base == "restitution":
            bad |= (a < 0) | (a > 1)
            need = "in [0, 1]"
        else:
            need = "finite"
        if bad.any():
            w = int(np.flatnonzero(bad)[0])
            if a.ndim == 3:  # x0, v0: the particle (the message held all of the world's rows: megabytes)
                i = int(np.argmax(~np.isfinite(a[w]).all(axis=1)))
                raise SceneError(f"vary {key!r}: world {w}, particle {i} has {a[w, i].tolist()!r} (must be {need})")
            shown = a[w].tolist() if a.ndim > 1 else float(a[w])
            raise SceneError(f"vary {key!r}: world {w} has {shown!r} (must be {need})")
        out[str(key)] = a
    return out


def _world_count(worlds) -> int:
    if not validate.is_integer(worlds) or worlds < 1:  # (np.timedelta64 is an np.integer)
        raise SceneError(f"worlds must be an integer >= 1, got {worlds!r}")
    return int(worlds)


#: Scalars of the precision a batch keeps per particle of each world, at least: x and v double
#: buffered, and the initial x0 and v0 (an estimate from below, for :func:`check_memory`).
WORLD_PARTICLE_SCALARS = 18


def check_memory(builder, worlds: int, precision="float32", check_counts: bool = True) -> None:
    """Refuses, before anything is allocated, ``worlds`` copies of ``builder``'s particles whose
    states alone would not fit in this machine's memory (SceneError naming the count; it was
    NumPy's "Maximum allowed size exceeded" or Warp's failed allocation), then (unless
    ``check_counts`` is false: a batch split over devices checks each shard's) totals beyond
    32-bit indices (``validate.world_counts``)."""
    from .precision import resolve_precision

    itemsize = np.dtype(resolve_precision(precision).np_dtype).itemsize
    n = builder.particle_count
    validate.memory(f"{int(worlds):,} worlds of {n:,} particles", int(worlds) * n,
                    particle_bytes=WORLD_PARTICLE_SCALARS * itemsize, check_counts=False)  # ((W, n) arrays)
    if check_counts:
        validate.world_counts(f"{int(worlds):,} worlds of {n:,} particles", worlds, n, builder.spring_count)


# --- the generated code of a batch --------------------------------------------------------------


def compose_batch(system, rows) -> Composition:
    """The batched fused code of ``system``'s forces and colliders: particledyn.fused.compose's
    functions with the world index ``w`` after the struct, each term's parameter ``rows(part,
    param)`` (a 2-D array [worlds, ...] or None) passed as its row ``F.param[w]``; a 1-D array
    there replaces the template's value for all worlds."""
    p = system.precision
    parts = []
    for force in system.forces:
        if not getattr(force, "batchable", True):  # a structure of the positions (a grid) to keep valid
            raise SceneError(f"pd.Batch: the force {force.name!r} keeps its own structure of the positions "
                             "(self-contact's hash grid), which a batch does not rebuild per world yet")
        got = force.fused_terms(system)
        if got is None:
            raise SceneError(f"pd.Batch: the force {force.name!r} has no fast-path terms (a batch runs only "
                             "forces with fused terms)")
        parts += [(force, t) for t in got]
    for collider in system.colliders:
        got = collider.fused_terms(system)
        if got is None:
            raise SceneError(f"pd.Batch: the collider {collider!r} has no fast-path terms")
        parts += [(collider, t) for t in (got.values() if isinstance(got, dict) else got)]
    types: dict = {"vec3": p.vec3, "scalar": p.scalar}
    funcs, fields, values, scatter_counts = {}, [], [], []
    calls = {kind: [] for kind in _STATE_ARGS}
    staged_calls, tables = [], []  # particle_force_staged's calls; the tables (field, value, type name, row)
    staged_scalars = 0
    for k, (part, term) in enumerate(parts):
        if term.kind not in _STATE_ARGS:
            raise SceneError(f"pd.Batch: term {term.func} of kind {term.kind!r} has no batched form")
        fname = f"term{k}"
        funcs[fname] = term.func
        f_lines, f_values, args = row_fields(k, part, term, types, "F", rows)
        fields += f_lines
        values += f_values
        if term.kind == "scatter":
            scatter_counts.append(int(term.count))
        state = _STATE_ARGS[term.kind] + (", t" if term.timed else "")  # a timed term takes the world's time
        calls[term.kind].append((fname, ", ".join(args + [state])))
        if term.kind == "particle":
            staged = list(args)
            for e, (name, value) in enumerate(f_values):
                row = args[e].endswith("[w]")  # (a varied parameter: world w's row of a 2-D array)
                size = _stageable(value, p, row)
                if size and staged_scalars + size <= STAGE_MAX_SCALARS:
                    staged_scalars += size
                    staged[e] = f"T.{name}"
                    tables.append((name, value, annotation(value.dtype, types), row))
            staged_calls.append((fname, ", ".join(staged + [state])))

    def body(kind: str) -> str:
        if kind == "particle":
            return "    f = f0\n" + "".join(f"    f = f + {fn}({a})\n" for fn, a in calls[kind]) + "    return f\n"
        if kind == "contact":
            return "".join(f"    f = {fn}({a})\n" for fn, a in calls[kind]) + "    return f\n"
        if kind == "respond":
            return "".join(f"    xi, vi = {fn}({a})\n" for fn, a in calls[kind]) + "    return xi, vi\n"
        return "".join(f"    if k == {j}:\n        {fn}({a})\n" for j, (fn, a) in enumerate(calls[kind])) + "    return 0\n"

    arrays = "x: wp.array(dtype=vec3), v: wp.array(dtype=vec3)"
    source = (
        "@wp.struct\nclass Forces:\n{fields}\n\n\n"
        "@wp.func\ndef particle_force(F: Forces, w: int, i: int, {arrays}, xi: vec3, vi: vec3, m: scalar, t: scalar,"
        " f0: vec3):\n{particle}\n\n"
        "@wp.func\ndef contact(F: Forces, w: int, i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar,"
        " t: scalar):\n"
        "{contact}\n\n"
        "@wp.func\ndef respond(F: Forces, w: int, i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3,"
        " free: scalar, dt: scalar, t: scalar):\n{respond}\n\n"
        "@wp.func\ndef scatter(F: Forces, w: int, k: int, e: int, {arrays}, t: scalar, f: wp.array(dtype=vec3)):\n"
        "{scatter}"
    ).format(fields="\n".join(fields) or "    unused: int", arrays=arrays, particle=body("particle"),
             contact=body("contact"), respond=body("respond"), scatter=body("scatter"))
    names = ("Forces", "particle_force", "contact", "respond", "scatter")
    if tables:
        source += _staged_source(tables, staged_calls, arrays, p)
        names += ("stage", "particle_force_staged")
        funcs["address_offset"] = kernels.address_offset
    digest, struct, particle_force, contact, respond, scatter, *staged_funcs = generate(source, names, funcs, types,
                                                                                        "batch")
    value = struct()
    for name, v in values:
        setattr(value, name, v)
    return Composition(struct=struct, value=value, particle_force=particle_force, contact=contact, respond=respond,
                       scatter=scatter, has_contact=bool(calls["contact"]), has_respond=bool(calls["respond"]),
                       has_scatter=bool(calls["scatter"]), scatter_counts=scatter_counts, external=[], key=digest,
                       source=source, staged_size=staged_scalars, stage=staged_funcs[0] if tables else None,
                       particle_force_staged=staged_funcs[1] if tables else None)


#: The most elements of a particle term's parameter table that the shared-memory symplectic step copies into
#: its block's shared memory (kernels/batch.py): a spring set's ks, kd and rest per class, gravity's g.
STAGE_MAX_ELEMENTS = 256
#: The most scalars of all the staged tables of a batch (the first tables in the force order that fit).
STAGE_MAX_SCALARS = 1024


def _stageable(value, precision, row: bool) -> int:
    """The scalars of world w's table ``value`` (a 1-D array, or with ``row`` a 2-D one read by row w) of
    the precision's scalar or vec3 with at most :data:`STAGE_MAX_ELEMENTS` elements; 0 for anything else (a
    per-particle array of a large scene, integers, a value)."""
    if not isinstance(value, wp.array) or value.ndim != (2 if row else 1) or value.dtype not in (precision.scalar,
                                                                                               precision.vec3):
        return 0
    length = int(value.shape[-1])
    return length * (3 if value.dtype is precision.vec3 else 1) if 0 < length <= STAGE_MAX_ELEMENTS else 0


def _staged_source(tables: list, staged_calls: list, arrays: str, precision) -> str:
    """The generated source of a batch's staged tables (``tables``: (field, value, type name, read by row
    w)): the struct ``ForcesStaged`` of their views, ``stage`` (each table copied to its place from ``base``,
    their sizes and offsets written in: constants, thread j of ``threads`` taking elements j, j + threads,
    ...) and ``particle_force_staged`` (``staged_calls``: the particle terms' calls with the tables from T)."""
    struct, copies, at = "", "", 0
    for e, (name, value, tname, row) in enumerate(tables):
        n = int(value.shape[-1])
        struct += f"    {name}: wp.array(dtype={tname}, ndim=1)\n"
        copies += (f"    s{e} = F.{name}{'[w]' if row else ''}\n"
                   f"    d{e} = wp.array(ptr=address_offset(base, {at}), shape=({n},), dtype={tname})\n"
                   f"    for e{e} in range(j, {n}, threads):\n"
                   f"        d{e}[e{e}] = s{e}[e{e}]\n"
                   f"    T.{name} = d{e}\n")
        at += n * wp.types.type_size_in_bytes(value.dtype)
    forces = "".join(f"    f = f + {fn}({a})\n" for fn, a in staged_calls)
    return (f"\n\n@wp.struct\nclass ForcesStaged:\n{struct}\n\n"
            f"@wp.func\ndef stage(F: Forces, w: int, base: wp.uint64, j: int, threads: int):\n"
            f"    T = ForcesStaged()\n{copies}    return T\n\n\n"
            f"@wp.func\ndef particle_force_staged(F: Forces, T: ForcesStaged, w: int, i: int, {arrays}, xi: vec3,"
            f" vi: vec3, m: scalar, t: scalar, f0: vec3):\n    f = f0\n{forces}    return f\n")


# --- one shard: the worlds on one device ----------------------------------------------------------


class Shard:
    """Worlds ``[first, first + world_count)`` of a batch, on one device (see :class:`Batch`).

    Args:
        builder: The template scene.
        vary: Checked per-world values (:func:`parse_vary`) of this shard's worlds.
        world_count: Worlds in the shard.
        device, precision: Where and how.
        graph_steps: Steps per captured CUDA graph (even; 0: no graphs).
        shared_state: The symplectic step's form (see :class:`Batch`): None chooses.
    """

    def __init__(self, builder, vary: dict, world_count: int, *, device="cpu", precision="float32",
                 graph_steps: int = 64, shared_state: bool | None = None, first_world: int = 0):
        self.template = system = builder.build(device=device, precision=precision)
        self.world_count = world_count
        #: The batch's index of this shard's world 0 (the shard's messages name the batch's worlds).
        self.first_world = int(first_world)
        self.device, self.precision = system.device, system.precision
        self.particle_count = n = system.particle_count
        self.cpu = self.device.is_cpu
        #: Whether the symplectic step runs one block a world with the world's state in shared memory.
        self.shared_state = kernels.shared_state_default(n, world_count, self.precision, self.device) \
            if shared_state is None else bool(shared_state)
        self.graph_steps = max(0, int(graph_steps) // 2 * 2)
        self._families = builder.spring_families()
        self.vary = {}
        self._rows = {}  # (id(part), param name) -> 2-D array of the varied parameter
        self._check_parts(vary)
        self._fill(vary, allocate=True)
        self.comp = compose_batch(system, lambda part, prm: self._rows.get((id(part), prm.name)))
        self.evaluation = kernels.evaluation(self.comp, self.precision, self.cpu, "mass_scale" in vary, "dt" in vary)
        W, dev, p = world_count, self.device, self.precision
        self._x = [wp.zeros((W, n), dtype=p.vec3, device=dev) for _ in range(2)]
        self._v = [wp.zeros((W, n), dtype=p.vec3, device=dev) for _ in range(2)]
        self._clock = [wp.zeros((W, 2), dtype=wp.float64, device=dev) for _ in range(2)]
        self.flag = wp.full((W, 2), kernels.NO_BLOWUP, dtype=wp.int32, device=dev)
        scatters = self.cpu and self.comp.has_scatter
        self.acc = wp.zeros((W, n if scatters else 1), dtype=p.vec3, device=dev)
        self.cur = 0
        self._frozen = np.zeros(W, dtype=bool)
        self._failures = {}
        self._recorded = {}
        self._graphs = {}
        self._scatter = kernels.cached_kernel(kernels.make_scatter_kernel, self.evaluation) if scatters else None
        self._work = {}
        self._diag = None
        #: Per world: the rk45 banks no longer hold the state (first run, reset, set, another solver).
        self._fresh45 = np.ones(W, dtype=bool)
        #: Per world: rk45's internal step size to start from (nan: none yet, the outer dt).
        self._step_size = np.full(W, np.nan)
        self._adaptive_solver = None
        #: Per world: rk45's accepted and rejected internal steps so far.
        self.internal_steps = np.zeros((W, 2), dtype=np.int64)
        #: Per world: 1 where the next Verlet step evaluates its starting acceleration afresh.
        self.fresh = wp.ones(W, dtype=wp.int32, device=dev)
        self._last_solver = None
        #: ((tol, max_iter, check_every), particledyn.batch_implicit.BatchImplicit) of the implicit steps.
        self._implicit = None
        self.reset(np.ones(W, dtype=bool))

    # --- parameters ---------------------------------------------------------------------------

    def _part(self, kind: str):
        from .colliders import Planes
        from .forces import Drag, Gravity, Springs

        cls = {"springs": Springs, "gravity": Gravity, "drag": Drag, "planes": Planes}[kind]
        got = [f for f in self.template.forces + self.template.colliders if type(f) is cls]
        return got

    def _check_parts(self, vary: dict) -> None:
        needs = {"stiffness_scale": "springs", "damping_scale": "springs", "gravity": "gravity", "drag": "drag",
                 "restitution": "planes", "friction": "planes"}
        for key in vary:
            kind = needs.get(key.partition(".")[0])
            if kind is None:
                continue
            got = self._part(kind)
            if kind == "planes":
                got = [c for c in got if c.plane_count]
            if len(got) != 1:
                what = {"springs": "springs", "gravity": "Gravity force", "drag": "Drag force", "planes": "planes"}[kind]
                raise SceneError(f"vary {key!r}: the scene has {'more than one' if got else 'no'} {what} to vary")
            if kind == "planes":  # (the shapes kept their own, in silence: drape's table and sphere)
                others = [c.name for c in self.template.colliders
                          if type(c) is not type(got[0]) and hasattr(c, key)]
                if others:
                    raise SceneError(f"vary {key!r} varies the planes' {key} only, and the scene's other colliders "
                                     f"({', '.join(others)}) would keep theirs: vary a scene whose only colliders "
                                     "are planes")

    def _spring_scales(self, vary: dict, base: str, springs, index) -> np.ndarray | None:
        """The per-world factor of each spring (``index`` None) or class (``index``: the class's
        first spring), shape [worlds, count], as (all) * (family): None if nothing varies."""
        keys = [k for k in vary if k.partition(".")[0] == base]
        if not keys:
            return None
        m = springs.spring_count
        sel = np.arange(m) if index is None else index
        out = np.ones((self.world_count, len(sel)))
        if base in vary:
            out = out * vary[base][:, None]
        for key in keys:
            fam = key.partition(".")[2]
            if not fam:
                continue
            member = np.zeros(m, dtype=bool)
            member[self._families[fam]] = True
            out = np.where(member[sel][None, :], out * vary[key][:, None], out)
        return out

    def _fill(self, vary: dict, *, allocate: bool) -> None:
        """Computes the varied parameters' arrays (allocated, or assigned in place)."""
        p, dev, W = self.precision, self.device, self.world_count
        system = self.template
        self.vary = {k: np.array(v) for k, v in vary.items()}

        def put(key, value, dtype):
            # a scaled value the precision cannot hold (float32: a stiffness 1e39) is refused, never inf
            validate.in_range(value, p, None, f"vary: the worlds' {_ROW_NAMES.get(key[1], key[1])}")
            if allocate:
                self._rows[key] = wp.array(value, dtype=dtype, device=dev)
            else:
                self._rows[key].assign(value.astype(p.np_dtype) if dtype is not p.vec3 else value)

        springs = self._part("springs")
        if springs and any(k.partition(".")[0] in ("stiffness_scale", "damping_scale") for k in vary):
            s = springs[0]
            s.slot_rest = False  # (the rows below are per parameter class: the walks that index them by class)
            classes, first = np.unique(s._class_of, return_index=True)
            fam_code = np.zeros(s.spring_count, dtype=np.int64)
            for code, name in enumerate(sorted(self._families), start=1):
                fam_code[self._families[name]] = code
            per_class = np.unique(np.stack([s._class_of, fam_code], axis=1), axis=0)
            if len(per_class) != len(classes):
                raise SceneError("pd.Batch: a spring parameter class spans two spring families; give the "
                                 "families distinct stiffness, damping or rest length")
            ks_c = self._spring_scales(vary, "stiffness_scale", s, first)
            kd_c = self._spring_scales(vary, "damping_scale", s, first)
            ks_table, kd_table = s.stiffness[first], s.damping[first]
            if ks_c is not None:
                put((id(s), "ks"), ks_table[None, :] * ks_c, p.scalar)
            if kd_c is not None:
                put((id(s), "kd"), kd_table[None, :] * kd_c, p.scalar)
            if self.cpu:  # the CPU scatter's (ks, kd, r): a row per world of the scaled classes, the
                # spring's class beside its ends (shared): the values of the per-spring table
                ks = ks_table[None, :] * ks_c if ks_c is not None else np.broadcast_to(ks_table, (W, len(first)))
                kd = kd_table[None, :] * kd_c if kd_c is not None else np.broadcast_to(kd_table, (W, len(first)))
                rest = np.broadcast_to(s.rest_length[first], (W, len(first)))
                put((id(s), "params"), np.stack([ks, kd, rest], axis=2).astype(p.np_dtype), p.vec3)
                if allocate:
                    ends = np.concatenate([s.ends, np.searchsorted(classes, s._class_of)[:, None]], axis=1)
                    self._rows[(id(s), "ends")] = wp.array(ends.astype(np.int32), dtype=wp.vec3i, device=dev)
        if "gravity" in vary:
            g = self._part("gravity")[0]
            validate.in_range(vary["gravity"], p, None, "vary 'gravity'")  # (before the cast makes it inf)
            put((id(g), "g"), vary["gravity"][:, None, :].astype(p.np_dtype), p.vec3)
        if "drag" in vary:
            d = self._part("drag")[0]
            put((id(d), "k"), vary["drag"][:, None], p.scalar)
        for key in ("restitution", "friction"):
            if key in vary:
                planes = [c for c in self._part("planes") if c.plane_count][0]
                put((id(planes), key), np.repeat(vary[key][:, None], planes.plane_count, axis=1), p.scalar)
        # masses: one shared row, or a row per world
        masses, nailed = system.masses, system.nailed
        scale = vary.get("mass_scale")
        m = masses[None, :] if scale is None else masses[None, :] * scale[:, None]
        inv = np.where(nailed, 0.0, 1.0 / np.where(nailed, 1.0, m))
        m = np.where(nailed & ~np.isfinite(m), 0.0, m)
        if scale is not None:
            validate.in_range(m, p, None, "vary 'mass_scale': a world's mass")
            validate.in_range(inv, p, None, "vary 'mass_scale': a world's inverse mass")
        if allocate:
            self.mass = wp.array(m, dtype=p.scalar, device=dev)
            self.inv_mass = wp.array(inv, dtype=p.scalar, device=dev)
        else:
            self.mass.assign(m.astype(p.np_dtype))
            self.inv_mass.assign(inv.astype(p.np_dtype))
        # the initial state: one shared row, or a row per world (a nailed particle's velocity is 0)
        x0 = vary.get("x0", system.positions()[None].astype(np.float64))
        v0 = vary.get("v0", system.velocities()[None].astype(np.float64))
        v0 = np.where(nailed[None, :, None], 0.0, v0)
        if "x0" in vary:
            validate.in_range(x0.reshape(-1, 3), p, "vary 'x0' particle", "position")
            self._check_resolution(x0)
        if "v0" in vary:
            validate.in_range(v0.reshape(-1, 3), p, "vary 'v0' particle", "velocity")
        if allocate:
            self.x0 = wp.array(x0.astype(p.np_dtype), dtype=p.vec3, device=dev)
            self.v0 = wp.array(v0.astype(p.np_dtype), dtype=p.vec3, device=dev)
        else:
            self.x0.assign(x0.astype(p.np_dtype))
            self.v0.assign(v0.astype(p.np_dtype))
        dt = vary.get("dt")
        if dt is not None:  # a step the precision holds (1e-300 in float32 stepped by zero, 1e300 by inf)
            validate.steps_in_range(dt, p, "vary 'dt'", first=self.first_world)
        if allocate:
            self.h_world = wp.array(dt if dt is not None else [0.0], dtype=p.scalar, device=dev)
            self.dt_world = wp.array(dt if dt is not None else [0.0], dtype=wp.float64, device=dev)
        elif dt is not None:
            self.h_world.assign(dt.astype(p.np_dtype))
            self.dt_world.assign(dt)

    def _check_resolution(self, x0: np.ndarray) -> None:
        """Refuses worlds' initial positions ``x0`` [W, n, 3] so far from the origin that the precision
        cannot resolve the scene's shortest spring (``validate.resolution``, as the template's build
        checks its own positions), naming the world and its particle."""
        from .forces import Springs

        rests = [f.rest_length for f in self.template.forces if isinstance(f, Springs)]
        r = np.concatenate(rests) if rests else np.zeros(0)
        shortest = float(r[r > 0].min()) if (r > 0).any() else 0.0
        try:
            validate.resolution(x0.reshape(-1, 3), shortest, self.precision)  # (the furthest particle of any world)
        except SceneError as e:
            w = e.item[1] // x0.shape[1]
            try:
                validate.resolution(x0[w], shortest, self.precision)
            except SceneError as in_world:
                raise SceneError(f"vary 'x0': world {self.first_world + w}: {in_world}") from None
            raise

    def set(self, key: str, values) -> None:
        """Replaces the per-world values of a parameter varied at build (checked values, see
        :func:`parse_vary`); derived values (inverse masses, per-spring tables) are recomputed."""
        if key not in self.vary:
            raise SceneError(f"batch.set({key!r}): the batch was built without varying {key!r} (its kernels read the "
                             f"template's value); build it with vary={{{key!r}: ...}}")
        vary = dict(self.vary)
        vary[key] = values
        self._fill(vary, allocate=False)
        self._recorded.clear()  # recorded again: the values derived from dt are assigned then
        self._graphs.clear()
        self.fresh.fill_(1)  # the forces changed: Verlet's cached accelerations are stale
        self._fresh45[:] = True

    # --- state ------------------------------------------------------------------------------------

    def reset(self, mask: np.ndarray) -> None:
        """Worlds where ``mask`` (bool [world_count]) back to their initial state, clock and watchdog."""
        m = wp.array(mask.astype(np.int32), dtype=wp.int32, device=self.device)
        per_x = int(self.x0.shape[0] > 1)
        per_v = int(self.v0.shape[0] > 1)
        k = self.cur
        typed_launch(kernels.reset_worlds, dim=(self.world_count, self.particle_count),
                  inputs=[m, self.x0, self.v0, per_x, per_v],
                  outputs=[self._x[k], self._v[k], self._clock[k], self.flag], device=self.device)
        if self.acc.shape[1] > 1:
            acc = self.acc.numpy()
            acc[mask] = 0.0
            self.acc.assign(acc)
        self._frozen[mask] = False
        fresh = self.fresh.numpy()
        fresh[mask] = 1
        self.fresh.assign(fresh)
        self._fresh45[mask] = True
        self._step_size[mask] = np.nan
        self.internal_steps[mask] = 0
        self._failures = {w: f for w, f in self._failures.items() if not mask[w]}

    def positions(self) -> np.ndarray:
        return self._x[self.cur].numpy()

    def velocities(self) -> np.ndarray:
        return self._v[self.cur].numpy()

    def clocks(self) -> np.ndarray:
        return self._clock[self.cur].numpy()

    # --- running ----------------------------------------------------------------------------------

    def _solver_name(self, solver) -> str:
        name = getattr(solver, "name", None)
        if name not in BATCH_SOLVERS:
            got = repr(name) if name is not None else f"{validate.short(solver)}, which is no solver"  # (was "None")
            raise SceneError(f"pd.Batch steps {', '.join(BATCH_SOLVERS)}; got {got}")
        return name

    def _zeros(self, name: str, per_particle: bool = True):
        """A (W, P) vec3 work array of the solvers, made on first use ((W, 1) where unused)."""
        got = self._work.get(name)
        if got is None:
            shape = (self.world_count, self.particle_count if per_particle else 1)
            got = self._work[name] = wp.zeros(shape, dtype=self.precision.vec3, device=self.device)
        return got

    def _per_world(self, name: str, values, dtype):
        """A per-world array of a value derived from the time step (assigned in place when dt changes)."""
        got = self._work.get(name)
        a = np.asarray(values)
        if got is None:
            got = self._work[name] = wp.array(a, dtype=dtype, device=self.device)
        elif self._work.get(name + "@") is not self.vary.get("dt"):
            got.assign(a.astype(np.float64 if dtype is wp.float64 else self.precision.np_dtype))
        self._work[name + "@"] = self.vary.get("dt")
        return got

    def _scatters(self, x, v, clock, offset: float, offsets=None, gate=None) -> list:
        """The CPU's scatter launches before an evaluation of every world at clock + offset [s]."""
        if self._scatter is None:
            return []
        W, dev = self.world_count, self.device
        offsets = self.dt_world if offsets is None else offsets
        gated, gate = (0, self.fresh) if gate is None else (1, gate)
        return [wp.launch(self._scatter, dim=W, inputs=[
            self.comp.value, k, count, x, v, clock, wp.float64(offset), offsets, gated, gate, self.flag, self.acc],
            device=dev, record_cmd=True).launch for k, count in enumerate(self.comp.scatter_counts)]

    def _launches(self, name: str, dt, src: int) -> list:
        key = (name, dt, src)
        got = self._recorded.get(key)
        if got is not None:
            return got
        p, dev, W, n = self.precision, self.device, self.world_count, self.particle_count
        s = p.scalar
        dst = 1 - src
        x, v, clock = self._x[src], self._v[src], self._clock[src]
        h = 0.0 if dt is None else dt
        dts = self.vary.get("dt", np.zeros(1))
        limit = s(self.template.blowup_limit)
        common = [self.comp.value, self.mass, self.inv_mass, self.template.free]
        ev = self.evaluation

        def launch(kernel, inputs):
            return wp.launch(kernel, dim=(W, n), inputs=inputs, device=dev, record_cmd=True).launch

        out = []
        if name == "symplectic-euler":
            cap = 0 if self.cpu else kernels.SHARED_MAX_REGISTERS if self.shared_state else \
                kernels.SYMPLECTIC_MAX_REGISTERS
            inputs = [*common, x, v, clock, s(h), wp.float64(h), self.h_world, self.dt_world, limit, self.acc,
                      self.flag, self._x[dst], self._v[dst], self._clock[dst]]
            out += self._scatters(x, v, clock, 0.0, self._per_world("zero", np.zeros(len(dts)), wp.float64))
            if self.shared_state:  # one block a world (on the CPU one thread)
                block = kernels.shared_block_dim(n, self.cpu)
                kernel = kernels.cached_kernel(kernels.make_symplectic_euler_step, ev, cap, n, block)
                out.append(wp.launch_tiled(kernel, dim=W, inputs=inputs, device=dev, record_cmd=True,
                                           block_dim=block).launch)
            else:
                kernel = kernels.cached_kernel(kernels.make_symplectic_euler_step, ev, cap)
                out.append(wp.launch(kernel, dim=(W, 1 if self.cpu else n), inputs=inputs, device=dev,
                                     record_cmd=True, **({} if self.cpu else {"block_dim": kernels.CUDA_BLOCK_DIM})
                                     ).launch)
        elif name == "verlet":
            with one_module("batch_verlet", ev.key):  # (made together: one module)
                begin, end = kernels.cached_kernel(kernels.make_verlet_steps, ev)
            x_pred, v_pred, a_cache = self._zeros("x_pred"), self._zeros("v_pred"), self._zeros("a_cache")
            a0 = self._zeros("a0", ev.has_respond)
            hh_w = self._per_world("hh", 0.5 * dts, p.scalar)
            zero = self._per_world("zero", np.zeros(len(dts)), wp.float64)
            if ev.has_respond:  # every step starts afresh
                out += self._scatters(x, v, clock, 0.0, zero)
            else:
                out += self._scatters(x, v, clock, 0.0, zero, gate=self.fresh)
            out.append(launch(begin, [*common, x, v, clock, self.fresh, s(h), s(0.5 * h), self.h_world, hh_w, self.acc,
                                      a_cache, a0, self.flag, x_pred, v_pred, self._v[dst]]))
            out += self._scatters(x_pred, v_pred, clock, h)
            out.append(launch(end, [*common, x, v, clock, x_pred, v_pred, a0, s(h), s(0.5 * h), wp.float64(h),
                                    self.h_world, hh_w, self.dt_world, limit, self.acc, a_cache, self.fresh,
                                    self.flag, self._x[dst], self._v[dst], self._clock[dst]]))
        elif name == "implicit-euler":
            out += self._implicit[1].launches(dt, src, dst)
        else:
            offsets, nexts, weights, divisor = _RUNGE_KUTTA[name]
            kernel = kernels.cached_kernel(kernels.make_rk_stage, ev)
            args = [(self._zeros(f"arg{j}_x"), self._zeros(f"arg{j}_v")) for j in range(min(2, len(weights) - 1))]
            sum_x, sum_v = self._zeros("sum_x"), self._zeros("sum_v")
            a0 = self._zeros("a0", ev.has_respond)
            hb = p.np_dtype(h) / p.np_dtype(divisor)
            hb_w = self._per_world(f"{name}_hb", dts.astype(p.np_dtype) / p.np_dtype(divisor), p.scalar)
            arg_x, arg_v = x, v
            for j, wt in enumerate(weights):
                last = j == len(weights) - 1
                out_x, out_v = (self._x[dst], self._v[dst]) if last else args[j % 2]
                c = 0.0 if last else nexts[j]
                t_w = self._per_world(f"{name}_t_offset{j}", offsets[j] * dts, wp.float64)
                coef_w = self._per_world(f"{name}_coef{j}", c * dts, p.scalar)
                out += self._scatters(arg_x, arg_v, clock, offsets[j] * h, t_w)
                out.append(launch(kernel, [*common, x, v, arg_x, arg_v, clock, s(wt), int(j == 0), int(last),
                                           wp.float64(offsets[j] * h), s(c * h), s(hb), s(h), wp.float64(h), t_w,
                                           coef_w, hb_w, self.h_world, self.dt_world, limit, self.acc, sum_x, sum_v,
                                           a0, self.flag, out_x, out_v, self._clock[dst]]))
                arg_x, arg_v = out_x, out_v
        self._recorded[key] = out
        return out

    def _graph(self, name: str, dt, src: int):
        key = (name, dt, src)
        graph = self._graphs.get(key)
        if graph is None:
            for k in (0, 1):  # recorded (work arrays allocated) before the capture
                self._launches(name, dt, k)
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                k = src
                for _ in range(self.graph_steps):
                    for launch in self._launches(name, dt, k):
                        launch()
                    k = 1 - k
            graph = self._graphs[key] = capture.graph
        return graph

    def launch(self, solver, dt, steps: int) -> tuple:
        """Queues ``steps`` steps of every world (no host synchronisation); returns what
        :meth:`finish` needs."""
        if dt is None and "dt" not in self.vary:
            raise SceneError("run: dt is None, but the batch does not vary 'dt'")
        if dt is not None and "dt" in self.vary:
            raise SceneError("run: the batch varies 'dt' per world; pass dt=None")
        if dt is not None:  # (float() took True as 1 s and "1e-3" as 1 ms, in silence)
            dt = validate.time_step(dt, "run: time step dt")
            validate.step_in_range(dt, self.precision)
        name = self._solver_name(solver)
        if name == "verlet" and self._last_solver != "verlet":  # the cached accelerations are another's
            self.fresh.fill_(1)
        self._last_solver = name
        if name == "implicit-euler":
            self._implicit_workspace(solver)
        start = (self.cur, self.clocks())
        if name in ("rk45", "dop853"):
            self._adaptive(solver, dt, int(steps))
            return start, dt
        self._fresh45[:] = True
        left = int(steps)
        graphs = self.graph_steps > 0  # CUDA graphs; on the CPU, Warp CPU graphs (no Python per step)
        if name == "implicit-euler":  # (the CG loop in a graph needs while nodes)
            graphs = graphs and self._implicit[1].capturable
        while left:
            if graphs and left >= self.graph_steps:
                wp.capture_launch(self._graph(name, dt, self.cur))
                left -= self.graph_steps
                continue
            for launch in self._launches(name, dt, self.cur):
                launch()
            self.cur = 1 - self.cur
            left -= 1
        return start, dt

    def _implicit_workspace(self, solver) -> None:
        """The implicit steps' workspace for ``solver``'s settings (made again when they change)."""
        from .batch_implicit import BatchImplicit

        key = (float(solver.tol), int(solver.max_iter), solver.check_every, solver.preconditioner == "multigrid")
        if self._implicit is None or self._implicit[0] != key:
            self._implicit = (key, BatchImplicit(self, solver))
            for cache in (self._recorded, self._graphs):
                for k in [k for k in cache if k[0] == "implicit-euler"]:
                    del cache[k]

    def iterations(self) -> np.ndarray:
        """CG iterations of each world's implicit steps so far, shape (W,) int64 (0 before any)."""
        if self._implicit is None:
            return np.zeros(self.world_count, dtype=np.int64)
        return self._implicit[1].total.numpy().astype(np.int64)

    def finish(self, started: tuple) -> None:
        """After :meth:`launch`: freezes the worlds that blew up at their last good state."""
        (start_cur, start_clock), dt = started
        flag = self.flag.numpy()
        raised = flag[:, 0] != kernels.NO_BLOWUP
        new = raised & ~self._frozen
        if not raised.any():
            return
        bad = flag[:, 0].astype(np.int64)
        parity = (bad - start_clock[:, 1].astype(np.int64)) % 2
        good = np.where(new, np.where(parity == 0, start_cur, 1 - start_cur), start_cur)
        take = raised & (good != self.cur)
        if new.any():  # the reports of the worlds that just blew up (their rows only)
            idx = np.flatnonzero(new)
            particle = flag[idx, 1].astype(np.int64)
            broken = 1 - good[idx]
            k = np.arange(len(idx))

            def pick(buffers, which, col=None):  # rows idx of buffer `which` (per world), at the particle
                a, b = buffers[0].numpy()[idx], buffers[1].numpy()[idx]
                if col is not None:
                    a, b = a[k, col], b[k, col]
                return np.where((which == 0)[:, None], a, b)

            comps = np.concatenate([pick(self._x, broken, particle), pick(self._v, broken, particle)], axis=1)
            out = ~(np.abs(comps) <= self.template.blowup_limit)
            first = np.where(out.any(axis=1), np.argmax(out, axis=1), 0)
            value = comps[k, first]
            clock_good = pick(self._clock, 1 - broken)
            dts = self.vary["dt"][idx] if dt is None else np.full(len(idx), dt)
            solves = (self._implicit[1].status(idx) if self._last_solver == "implicit-euler"
                      else [(cg_kernels.CONVERGED, 0, 0.0)] * len(idx))
            for j, w in enumerate(idx):
                t_good = float(clock_good[j, 0])
                status, iterations, residual = solves[j]
                if status != cg_kernels.CONVERGED:  # the solve failed: the step was not taken
                    self._failures[int(w)] = (int(bad[w]), t_good, self._implicit[1].largest_residual(int(w)),
                                              (status, iterations, residual), None, int(clock_good[j, 1]), t_good)
                    continue
                self._failures[int(w)] = (int(bad[w]) + 1, t_good + float(dts[j]), int(particle[j]),
                                          "position" if first[j] < 3 else "velocity", float(value[j]),
                                          int(clock_good[j, 1]), t_good)
        if take.any():
            src = 1 - self.cur
            typed_launch(kernels.take_rows, dim=(self.world_count, self.particle_count),
                      inputs=[wp.array(take.astype(np.int32), dtype=wp.int32, device=self.device),
                              self._x[src], self._v[src], self._clock[src]],
                      outputs=[self._x[self.cur], self._v[self.cur], self._clock[self.cur]], device=self.device)
        self._frozen |= raised

    # --- adaptive steps: a step size per world ---------------------------------------------------

    def _adaptive(self, solver, dt, steps: int) -> None:
        """``steps`` outer steps of RK45 or DOP853 for every world, each world with its own internal
        step size and step count: each attempt one launch per stage for the worlds still inside their
        outer step, each world's sums of error terms, then the solo solver's step-size control
        (solvers/embedded.py StepControl: one kernel, a thread a world, on the shard's device). A
        world whose error cannot be met is frozen and reported."""
        from .solvers import dop853 as dop
        from .solvers import embedded
        from .solvers import rk45 as method

        name = solver.name
        if self.template.colliders:
            raise SceneError(f"pd.Batch: {name} runs scenes without colliders (the solo step responds once per "
                             "outer step); use symplectic-euler, verlet or rk4")
        if not solver.adaptive:
            raise SceneError(f"pd.Batch: {name} with adaptive=False is not batched; use rk4")
        p, dev, W, n = self.precision, self.device, self.world_count, self.particle_count
        ev = self.evaluation
        eight = name == "dop853"
        from .kernels.solvers.embedded import Method

        if eight:
            _, a_table, e_table = dop.tableau()
            c = np.asarray(dop._C + (1.0,), dtype=np.float64)
            pair = Method(12, dop.pattern())
        else:
            a_table = method._dense()
            e_table = np.array(method._E)
            c = np.asarray(method._C, dtype=np.float64)
            pair = Method(6)
        last_row = pair.last
        with one_module(f"batch_embedded_{pair.last}", ev.key):  # (made together: one module)
            start, first, stage, deriv, scatter = kernels.cached_kernel(kernels.make_embedded_kernels, ev, pair)
        stages = len(c) - 1
        st = self._work.get(name)
        vec2 = wp.vec2d if p.name == "float64" else wp.vec2f
        if st is None:
            st = self._work[name] = {
                "a": wp.array(a_table.astype(p.np_dtype), dtype=p.scalar, device=dev),
                "e": wp.array(e_table.astype(p.np_dtype), dtype=p.scalar, device=dev),
                "xb": wp.zeros((4, W, n), dtype=p.vec3, device=dev), "vb": wp.zeros((4, W, n), dtype=p.vec3, device=dev),
                "par": wp.zeros(W, dtype=wp.int32, device=dev), "r0": wp.zeros(W, dtype=wp.int32, device=dev),
                "times": wp.zeros((W, len(c)), dtype=wp.float64, device=dev), "h": wp.zeros(W, dtype=p.scalar, device=dev),
                "t0": wp.zeros(W, dtype=wp.float64, device=dev), "active": wp.zeros(W, dtype=wp.int32, device=dev),
            }
            st["kb"] = wp.zeros((W, last_row + 1, 2 * n), dtype=p.vec3, device=dev)
            # each world's error terms; on a GPU on a row of a multiple of 64 terms: every row starts
            # 256-byte aligned, as the solo solver's own array does (a device sum may read an aligned
            # start in wider loads, in another order)
            row = 2 * n if self.cpu else -(-2 * n // 64) * 64
            st["w"] = wp.zeros((W, row), dtype=vec2 if eight else p.vec3, device=dev)
            if eight:
                st.update({"sx": wp.zeros((W, n), dtype=p.vec3, device=dev),
                           "sv": wp.zeros((W, n), dtype=p.vec3, device=dev),
                           "sout": wp.zeros((W, 2 * n), dtype=p.vec3, device=dev),
                           "sclock": wp.zeros((W, 2), dtype=wp.float64, device=dev)})
        stage_arrays = [st["kb"]]
        free = ~self.template.nailed
        free_count = 6 * int(np.count_nonzero(free))
        x_all, v_all = self._x[self.cur].numpy(), self._v[self.cur].numpy()
        y_free = np.abs(np.concatenate([x_all[:, free], v_all[:, free]], axis=1))
        rtol, atol = embedded.resolve_tolerances(name, *solver._given, p, float(y_free.max()) if y_free.size
                                               else 1.0, solver.default_tolerances)
        rtol_s, atol_s = p.scalar(rtol), p.scalar(atol)
        dts = self.vary["dt"] if dt is None else np.full(W, dt)
        live = ~self._frozen
        if self._adaptive_solver != name:  # the banks and step sizes are another method's
            self._fresh45[:] = True
            self._step_size[:] = np.nan
            self._adaptive_solver = name
        # worlds whose state changed since their last adaptive step (first run, reset, set, another
        # solver): the state into their bank slot, and its derivative into their FSAL row; the others
        # go on from their banks (as the solo solver's FSAL cache)
        par = st["par"].numpy().copy()
        clock = self.clocks()
        t_world = clock[:, 0].copy()
        common = [self.comp.value, self.mass, self.inv_mass, self.template.free]
        scatters = self._scatter is not None

        def scatter_launches(m, slot):
            if scatters:
                for k, count in enumerate(self.comp.scatter_counts):
                    wp.launch(scatter, dim=W, inputs=[self.comp.value, k, count, m, slot, st["xb"], st["vb"],
                                                               st["par"], st["times"], st["active"], self.acc],
                              device=dev)

        fresh = self._fresh45 & live
        if fresh.any():
            xb, vb = st["xb"].numpy(), st["vb"].numpy()
            rows = np.flatnonzero(fresh)
            xb[par[rows], rows] = x_all[rows]
            vb[par[rows], rows] = v_all[rows]
            st["xb"].assign(xb)
            st["vb"].assign(vb)
            st["active"].assign(fresh.astype(np.int32))
            st["t0"].assign(t_world)
            times = np.zeros((W, len(c)))
            times[:, 0] = t_world
            st["times"].assign(times)
            scatter_launches(0, -1)
            wp.launch(start, dim=(W, n), inputs=[*common, st["xb"], st["vb"], st["par"], st["r0"], st["t0"],
                                                 st["active"], self.acc, *stage_arrays], device=dev)
            self._fresh45 &= ~fresh
        # each world's sums of its error terms, [W] on the device: the solo sums of the world's row
        if "sums" not in st:
            from .solvers.rk45 import error_sums_array

            st["sums"] = wp.zeros(W, dtype=vec2, device=dev) if eight else error_sums_array(dev, p, W)
            st["control"] = StepControl(solver, dev, W)
        if eight:
            w_rows = [st["w"][j][: 2 * n] for j in range(W)]
        else:  # the error terms of each world as one flat row of scalars (the solo solver's flat array)
            terms = wp.array(ptr=st["w"].ptr, dtype=p.scalar, shape=(W, 3 * st["w"].shape[1]), device=dev,
                             copy=False)[:, : 6 * n]
            w_rows = [terms[j] for j in range(W)]
        sum_rows = [st["sums"][j:j + 1] for j in range(W)]
        host_sums = st["sums"].numpy() if self.cpu else None  # (a view of host memory)

        def first_steps(t0, worlds):
            """DOP853's first internal step of each world in ``worlds`` (Hairer's, as the solo solver's
            initial_step on the world's state and FSAL stage), shape [W] (nan elsewhere)."""
            out = np.full(W, np.nan)
            if solver.first_step is not None:
                out[worlds] = solver.first_step
                return out
            mask = embedded.free_components(self.template)
            xb, vb = st["xb"].numpy(), st["vb"].numpy()
            kb = st["kb"].numpy()
            r0 = np.where(par == 0, 0, 12)
            y0 = {}
            h0s = np.zeros(W)
            stage_x, stage_v = np.zeros((W, n, 3), dtype=p.np_dtype), np.zeros((W, n, 3), dtype=p.np_dtype)
            for w in np.flatnonzero(worlds):  # (only the worlds starting without a step size)
                y = np.concatenate([xb[par[w], w], vb[par[w], w]]).reshape(-1).astype(np.float64)
                f = kb[w, r0[w]].reshape(-1).astype(np.float64)
                scale = atol + np.abs(y[mask]) * rtol
                with np.errstate(over="ignore"):  # (a tiny atol: inf, taken by first_trial and first_size)
                    d0 = float(np.sqrt(np.mean((y[mask] / scale) ** 2)))
                    d1 = float(np.sqrt(np.mean((f[mask] / scale) ** 2)))
                h0 = dop.first_trial(d0, d1, float(dts[w]))
                arg = (y + h0 * f).astype(p.np_dtype).reshape(2 * n, 3)
                stage_x[w], stage_v[w] = arg[:n], arg[n:]
                y0[w], h0s[w] = (y, f, scale, d1), h0
            st["sx"].assign(stage_x)
            st["sv"].assign(stage_v)
            sclock = np.zeros((W, 2))
            sclock[:, 0] = t0 + h0s
            st["sclock"].assign(sclock)
            st["active"].assign(worlds.astype(np.int32))
            if scatters:
                zeros = wp.zeros(W, dtype=wp.float64, device=dev)  # (no per-world offset: the time is sclock)
                for k, count in enumerate(self.comp.scatter_counts):
                    wp.launch(self._scatter, dim=W, inputs=[
                        self.comp.value, k, count, st["sx"], st["sv"], st["sclock"], wp.float64(0.0), zeros, 1,
                        st["active"], self.flag, self.acc], device=dev)
            t_first = wp.array(t0 + h0s, dtype=wp.float64, device=dev)
            wp.launch(deriv, dim=(W, n), inputs=[*common, st["sx"], st["sv"], t_first, st["active"], self.acc,
                                                 st["sout"]], device=dev)
            f1_all = st["sout"].numpy()
            for w in np.flatnonzero(worlds):
                y, f, scale, d1 = y0[w]
                h0 = h0s[w]
                f1 = f1_all[w].reshape(-1).astype(np.float64)
                with np.errstate(over="ignore"):
                    d2 = float(np.sqrt(np.mean(((f1[mask] - f[mask]) / scale) ** 2))) / h0
                out[w] = dop.first_size(h0, d1, d2, float(dts[w]), solver.error_order)
            return out

        def attempt(t, hs, going):
            st["times"].assign(t[:, None] + c[None, :] * hs[:, None])
            st["h"].assign(hs.astype(p.np_dtype))
            st["active"].assign(going.astype(np.int32))
            wp.launch(first, dim=(W, n), inputs=[st["a"], st["r0"], st["par"], st["h"], st["active"], *stage_arrays,
                                                 st["xb"], st["vb"]], device=dev)
            for m in range(1, stages + 1):
                arg = -2 if m == stages else 2 + (m - 1) % 2
                out = -2 if m == stages - 1 else 2 + m % 2
                scatter_launches(m, arg)
                wp.launch(stage, dim=(W, n), inputs=[*common, st["a"], st["e"], m, arg, out, st["par"], st["r0"],
                                                     st["times"], st["h"], st["active"], atol_s, rtol_s, self.acc,
                                                     st["xb"], st["vb"], *stage_arrays, st["w"]], device=dev)
            if not eight and self.cpu:  # the solo sums, NumPy's float64 pairwise sum of each world's row at once
                # (a reduction over the contiguous last axis sums each row as the 1-D sum does)
                host_sums[:] = np.sum(terms.numpy(), axis=1, dtype=np.float64)
            else:  # the solo sums on CUDA (and DOP853's): Warp's array_sum of each world's row, the same
                # call on the same row as the solo system's sum, without a synchronisation per world
                for w in np.flatnonzero(going):
                    wp.utils.array_sum(w_rows[w], out=sum_rows[w])
            return st["sums"]

        control = st["control"]
        steps_done = np.zeros(W, dtype=np.int64)
        if "kept" not in st:  # each world's state at the start of its outer step (a failed step leaves it there)
            st["kept"] = (wp.zeros(W, dtype=wp.int32, device=dev), wp.zeros((W, n), dtype=p.vec3, device=dev),
                          wp.zeros((W, n), dtype=p.vec3, device=dev), wp.zeros((W, 2), dtype=wp.float64, device=dev))
        keep, x_kept, v_kept, clock_kept = st["kept"]
        was_live = live.copy()

        def keep_step_start():
            for slot in (0, 1):  # the state is bank slot par[w] of each world
                keep.assign((live & (par == slot)).astype(np.int32))
                typed_launch(kernels.take_rows, dim=(W, n),
                             inputs=[keep, st["xb"][slot], st["vb"][slot], self._clock[self.cur]],
                             outputs=[x_kept, v_kept, clock_kept], device=dev)

        for _ in range(steps):
            if free_count == 0:  # nothing moves, but the clocks run, as alone (they stayed at 0)
                t_world = np.where(live, t_world + dts, t_world)
                steps_done += live
                continue
            keep_step_start()
            t0 = t_world.copy()
            h = np.where(np.isnan(self._step_size), dts, self._step_size)
            starting = live & np.isnan(self._step_size)
            if eight and starting.any():
                h = np.where(starting, first_steps(t0, starting), h)
            elapsed = np.zeros(W)
            attempts = np.zeros(W, dtype=np.int64)
            rejected = np.zeros(W, dtype=bool)
            going = live.copy()
            while going.any():
                final = elapsed + h * (1.0 + 1e-8) >= dts
                hs = np.where(final, dts - elapsed, h)
                t = t0 + elapsed
                sums = attempt(t, hs, going)
                attempts += going
                # the solo controller on the same device (kernels/solvers/embedded.py step_control)
                _, accepted, h1 = control(sums, free_count, h, hs, final, rejected, going)
                ok = going & (accepted != 0.0)
                # accepted: the solution is the state (slots and FSAL rows swap)
                par = np.where(ok, 1 - par, par).astype(np.int32)
                elapsed = np.where(ok, np.where(final, dts, elapsed + hs), elapsed)
                h = np.where(going, h1, h)
                bad = going & ~ok
                self.internal_steps[:, 0] += ok
                self.internal_steps[:, 1] += bad
                rejected = np.where(ok, False, np.where(bad, True, rejected))
                st["par"].assign(par)
                st["r0"].assign(np.where(par == 0, 0, last_row).astype(np.int32))
                going = going & (elapsed < dts)
                fail = going & ((attempts >= solver.max_steps)
                                | (h <= 4.0 * np.finfo(np.float64).eps * np.maximum(np.abs(t), dts)))
                for w in np.flatnonzero(fail):  # only the worlds that failed
                    # (as the solo solver's error: the steps taken, the time reached, the largest error term's
                    # particle in the last attempt)
                    if eight:
                        worst = int(np.argmax(np.nan_to_num(st["w"][int(w)].numpy()[: 2 * n, 0], nan=np.inf))) % n
                    else:
                        worst = int(np.argmax(np.nan_to_num(terms[int(w)].numpy(), nan=np.inf))) % (3 * n) // 3
                    self._failures[int(w)] = (int(clock[w, 1] + steps_done[w]), float(t[w]), worst,
                                              f"{name}: could not meet rtol={rtol:g}, atol={atol:g} "
                                              f"({int(attempts[w])} internal steps, step size down to {h[w]:.3g} s; "
                                              f"largest error at particle {worst})",
                                              None, int(clock[w, 1] + steps_done[w]), float(t_world[w]))
                live &= ~fail
                going &= ~fail
            self._step_size = np.where(live, h, self._step_size)
            t_world = np.where(live, t_world + dts, t_world)
            steps_done += live
        # the state back from each world's slot (a failed world's: its last accepted state); the clocks
        self._frozen |= ~live
        x_b, v_b = st["xb"].numpy(), st["vb"].numpy()
        rows = np.arange(W)
        x_new, v_new = x_b[par, rows], v_b[par, rows]
        failed = was_live & ~live  # (their banks hold the failed step's last accepted internal state, not a step's end)
        if failed.any():
            x_new[failed], v_new[failed] = x_kept.numpy()[failed], v_kept.numpy()[failed]
        self._x[self.cur].assign(x_new)
        self._v[self.cur].assign(v_new)
        clock[:, 0] = t_world
        clock[:, 1] = clock[:, 1] + steps_done
        self._clock[self.cur].assign(clock)

    def check_first_step(self, name: str, given, dt) -> None:
        """Refuses, before any step, a ``first_step`` [s] at or below the smallest internal step
        (4 float64 eps of max(|t|, dt)) of a world that starts its adaptive steps afresh, as the solo solver
        does (the batch took it, and its worlds failed blaming the tolerances, or ran on)."""
        if given is None:
            return
        dts = self.vary["dt"] if dt is None else np.full(self.world_count, float(dt))
        t = self.clocks()[:, 0]
        fresh = np.isnan(self._step_size) | (self._adaptive_solver != name)
        floor = 4.0 * np.finfo(np.float64).eps * np.maximum(np.abs(t), dts)
        low = ~self._frozen & fresh & (float(given) <= floor)
        if low.any():
            w = int(np.argmax(low))
            raise SceneError(f"world {self.first_world + w}: {name}: first_step = {float(given):g} s is at or below the "
                             f"smallest internal step it takes at t = {t[w]:g} s with dt = {dts[w]:g} s ({floor[w]:.3g} "
                             f"s: 4 float64 eps of max(|t|, dt)): give a larger first_step, or None to let it choose")

    def internal_counts(self) -> np.ndarray:
        return self.internal_steps.copy()

    def blown_up(self) -> np.ndarray:
        return np.flatnonzero(self._frozen)

    def failure(self, w: int) -> InstabilityError | None:
        got = self._failures.get(int(w))
        if got is None:
            return None
        step, t, particle, what, value, step_good, t_good = got
        world = self.first_world + int(w)  # (the batch's index)
        if isinstance(what, tuple):  # an implicit step whose solve did not converge
            from .solvers.implicit import ConvergenceError

            status, iterations, residual = what
            solver = self._implicit[1]
            if status == cg_kernels.BROKE_DOWN:
                why = "the system matrix stopped being positive definite or finite (p . A p <= 0 or NaN)"
            else:
                why = (f"relative residual {residual:.3g} > tol {solver.tol:g} after {iterations} iterations "
                       f"(max_iter = {solver.max_iter})")
            return ConvergenceError(
                f"world {world} at step {step} (t = {t:.6g} s): implicit-euler's conjugate gradients did not converge: "
                f"{why}; largest residual at particle {particle}; the world holds its last good state (step "
                f"{step_good}, t = {t_good:.6g} s); raise max_iter, loosen tol or reduce dt",
                step=step, time=t, particle=particle, iterations=iterations, residual=residual)
        if value is None:  # an adaptive world that could not meet its tolerances
            return InstabilityError(f"world {world} at step {step} (t = {t:.6g} s): {what}; the world holds its last "
                                    f"good state (step {step_good}, t = {t_good:.6g} s)",
                                    step=step, time=t, particle=particle)
        # (a field singular where the particle was, in the world's last good state: the cause, named)
        singular = singular_field(self.template.forces, self._x[self.cur][int(w)], particle, self.template.colliders,
                                  self._v[self.cur][int(w)], t_good, t - t_good)
        return InstabilityError(
            f"world {world} blew up at step {step} (t = {t:.6g} s): particle {particle} has {what} component {value!r}; "
            f"the world holds its last good state (step {step_good}, t = {t_good:.6g} s)"
            + (f"; {singular}" if singular is not None else ""),
            step=step, time=t, particle=particle)

    # --- diagnostics ------------------------------------------------------------------------------

    def spring_arrays(self):
        """(ends [M, 2], rest [M], ks per world [W or 1, M]) of the scene's springs, or None."""
        springs = self._part("springs")
        if not springs:
            return None
        s = springs[0]
        ks = self._spring_scales(self.vary, "stiffness_scale", s, None)
        ks = s.stiffness[None, :] if ks is None else s.stiffness[None, :] * ks
        return s.ends, s.rest_length, ks

    def diagnostics(self) -> np.ndarray:
        """Per world [kinetic, gravity, spring energy [J], largest |strain|, largest speed [m/s]],
        shape (W, 5) float64, computed on the device (one thread a world, sums in index order)."""
        p, dev = self.precision, self.device
        if self._diag is None:
            springs, gravity = self._part("springs"), self._part("gravity")
            if springs:
                s = springs[0]
                ends, cls, rest = s._ends_array(self.template), s._cls, s._rest
            else:
                ends = wp.zeros(0, dtype=wp.vec2i, device=dev)
                cls = wp.zeros(0, dtype=wp.int32, device=dev)
                rest = wp.zeros(1, dtype=p.scalar, device=dev)
            g = wp.zeros((1, 1), dtype=p.vec3, device=dev)
            if gravity:
                g = self._rows.get((id(gravity[0]), "g"))
                if g is None:
                    g = wp.array(gravity[0]._g.numpy()[None], dtype=p.vec3, device=dev)
            self._diag = [ends, cls, rest, g, int(bool(gravity)), wp.zeros((self.world_count, 5), dtype=wp.float64,
                                                                        device=dev)]
        ends, cls, rest, g, has_g, out = self._diag
        springs = self._part("springs")
        ks = wp.zeros((1, 1), dtype=p.scalar, device=dev)
        if springs:
            s = springs[0]
            first = np.unique(s._class_of, return_index=True)[1]
            scale = self._spring_scales(self.vary, "stiffness_scale", s, first)
            table = s.stiffness[first][None, :] * (scale if scale is not None else 1.0)
            ks = self._work.get("diag_ks")
            if ks is None or ks.shape != table.shape:
                ks = self._work["diag_ks"] = wp.array(table, dtype=p.scalar, device=dev)
            else:
                ks.assign(table.astype(p.np_dtype))
        k = self.cur
        typed_launch(kernels.world_diagnostics, dim=self.world_count,
                  inputs=[self.mass, self.template.free, g, has_g, ends, cls, ks, rest, self._x[k], self._v[k]],
                  outputs=[out], device=dev)
        return out.numpy()

    def nailed(self) -> np.ndarray:
        """Which particles are nailed, shape (P,) bool."""
        return self.template.nailed

    def other_potentials(self) -> np.ndarray:
        """Each world's potential energy [J] of the forces :meth:`diagnostics` leaves out (angle springs,
        attractors: they run with the template's values in every world), at its positions, shape (W,)."""
        from .forces import Gravity, Springs
        from .forces.base import Force

        others = [f for f in self.template.forces if type(f) not in (Springs, Gravity)
                  and type(f).potential_energy is not Force.potential_energy]
        out = np.zeros(self.world_count)
        if others:
            x = self._x[self.cur]
            for j in range(self.world_count):  # a loop over worlds (a launch or two each), not particles
                out[j] = sum(f.potential_energy(self.template, x[j]) for f in others)
        return out


class _Bounds:
    """One world's stability bounds, in the shape solvers read them from a system."""

    def __init__(self, omega: float, rate: float, floor: tuple):
        self._omega, self._rate, self._floor = float(omega), float(rate), (float(floor[0]), float(floor[1]))

    def omega_max(self) -> float:
        return self._omega

    def damping_rate_max(self) -> float:
        return self._rate

    def damping_floor(self) -> tuple:
        return self._floor


# --- the batch ------------------------------------------------------------------------------------


class Batch:
    """``worlds`` independent copies of ``builder``'s scene, stepped together (module docstring).

    Args:
        builder: The template scene (a :class:`particledyn.Builder`).
        worlds: N >= 1.
        vary: Parameter name -> per-world values (the keys and shapes in the module docstring).
        device: Where the worlds run ("cpu", "cuda:0", ...).
        precision: "float32" or "float64".
        devices: Several devices: the worlds split into contiguous blocks, one per entry.
        engine: "local" (shards in this process) or "ray" (a Ray actor per shard).
        graph_steps: Steps per captured CUDA graph (even; 0: no graphs).
        shared_state: The symplectic step's form. None (default) chooses: on CUDA, where a world's
            x and v fit :data:`particledyn.kernels.batch.SHARED_STATE_BYTES` (32 x 32 cloths in
            either precision) and a shard has at least 4 worlds an SM, one block a world that
            loads the world's state into shared memory once and reads the spring walk's
            neighbours there; else (and on the CPU) a thread a particle (on the CPU a thread a
            world). True or False forces one (the same bits either way; for measurements and
            tests).

    Raises:
        SceneError: naming the offending vary key, world and value, or the bad count.
    """

    def __init__(self, builder, worlds: int, vary: dict | None = None, *, device="cpu", precision="float32",
                 devices=None, engine: str = "local", graph_steps: int = 64, shared_state: bool | None = None):
        from .builder import Builder

        if not isinstance(builder, Builder):  # (a built system, None: an AttributeError further on)
            hint = " (pass the scene's pd.Builder, not the system it built)" if hasattr(builder, "deriv_eval") else ""
            raise SceneError(f"Batch: builder must be a pd.Builder{hint}, got {validate.short(builder)}")
        self.world_count = _world_count(worlds)
        check_memory(builder, self.world_count, precision, check_counts=False)
        self.vary = parse_vary(vary, self.world_count, builder)
        self.builder = builder
        # (checked, never coerced: shared_state="no" is truthy, graph_steps=3 ran as 2, devices="cpu" as 'c', 'p', 'u')
        if shared_state is not None:
            shared_state = validate.boolean(shared_state, "Batch: shared_state")
        graph_steps = validate.count(graph_steps, "Batch: graph_steps")
        if graph_steps % 2:
            raise SceneError(f"Batch: graph_steps must be even (the state's two buffers), got {graph_steps}")
        if devices is None:
            devices = [device]
        if isinstance(devices, str):
            raise SceneError(f"Batch: devices must be a list of device names, got {devices!r} "
                             f"(one device: device={devices!r})")
        devices = list(devices)
        if not devices:
            raise SceneError("devices must name at least one device")
        if len(devices) > self.world_count:
            raise SceneError(f"{len(devices)} devices for {self.world_count} worlds: at most one device per world")
        blocks = np.array_split(np.arange(self.world_count), len(devices))
        most = -(-self.world_count // len(devices))  # (the largest shard's worlds: each shard's arrays and indices)
        validate.world_counts(f"{most:,} worlds of {builder.particle_count:,} particles"
                              + (f" (a shard of {self.world_count:,} on {len(devices)} devices)" if len(devices) > 1 else ""),
                              most, builder.particle_count, builder.spring_count)
        #: First world of each shard, and the end.
        self.offsets = np.array([b[0] for b in blocks] + [self.world_count])
        if engine == "local":
            self.shards = [Shard(builder, self._slice(b), len(b), device=d, precision=precision,
                                 graph_steps=graph_steps, shared_state=shared_state, first_world=b[0])
                           for b, d in zip(blocks, devices)]
        elif engine == "ray":
            from .batch_ray import RayShard

            self.shards = [RayShard(Shard, builder, self._slice(b), len(b), device=d, precision=precision,
                                    graph_steps=graph_steps, shared_state=shared_state, first_world=b[0])
                           for b, d in zip(blocks, devices)]
        else:
            raise SceneError(f"engine must be 'local' or 'ray', got {engine!r}")
        self.particle_count = builder.particle_count
        #: The steps (None: the worlds' own) whose resolution the worlds' states passed (:meth:`_check_motion`).
        self._motion_checked = set()
        from .precision import resolve_precision

        self._precision = resolve_precision(precision)

    def __repr__(self) -> str:
        keys = ", ".join(self.vary) or "nothing"
        return (f"Batch(worlds={self.world_count}, particles={self.particle_count}, varying {keys}, "
                f"shards={len(self.shards)})")

    def _slice(self, block) -> dict:
        return {k: v[block[0]:block[-1] + 1] for k, v in self.vary.items()}

    def _locate(self, i) -> tuple:
        if not validate.is_integer(i) or not 0 <= i < self.world_count:
            raise SceneError(f"world {i!r} out of range (the batch has {self.world_count} worlds)")
        k = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return self.shards[k], int(i - self.offsets[k])

    def _mask(self, mask) -> np.ndarray:
        a = np.asarray(mask)
        if a.dtype == bool:
            if a.shape != (self.world_count,):
                raise SceneError(f"reset: a mask needs shape ({self.world_count},), got {a.shape}")
            return a
        idx = a.reshape(-1)
        if not idx.size:  # ([] is float64 to NumPy: no worlds)
            return np.zeros(self.world_count, dtype=bool)
        if not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= self.world_count:
            raise SceneError(f"reset: world indices must be integers in [0, {self.world_count}), got {mask!r}")
        out = np.zeros(self.world_count, dtype=bool)
        out[idx] = True
        return out

    # --- running ----------------------------------------------------------------------------------

    def run(self, solver, dt: float | None, steps: int) -> None:
        """Advances every world that has not blown up by ``steps`` steps of ``solver`` (its CLI name
        or object) at ``dt`` [s] (None: each world's own ``vary["dt"]``). Worlds that blow up are
        frozen at their last good state (:meth:`blown_up`); nothing is raised for them."""
        if isinstance(solver, str):
            from .solvers import make_solver

            solver = make_solver(solver)
        steps = validate.count(steps, "run: steps")  # (1.5 is refused, as by system.run)
        if steps == 0:
            return
        if dt is not None:
            dt = validate.time_step(dt, "run: time step dt")
        if dt not in self._motion_checked:  # (once per step, until a set or a reset changes the worlds)
            self._check_motion(dt)
            self._motion_checked.add(dt)
        if getattr(solver, "name", None) == "dop853" and getattr(solver, "first_step", None) is not None:
            for s in self.shards:  # (every shard before any steps: a refusal leaves every world as it was)
                s.check_first_step(solver.name, solver.first_step, dt)
        started = [s.launch(solver, dt, steps) for s in self.shards]
        for s, got in zip(self.shards, started):
            s.finish(got)

    def _check_motion(self, dt) -> None:
        """Refuses worlds with a free particle so far from the origin that a step of ``dt`` (None: each
        world's ``vary["dt"]``) is lost to rounding, as ``system.run`` refuses the scene
        (``validate.step_resolution``, with each world's gravity), naming the world and the particle (a
        world at x = 1e7 m in float32 at 1 m/s ran, its particle never moving, in silence)."""
        W, n = self.world_count, self.particle_count
        dts = self.vary.get("dt") if dt is None else np.full(W, dt)
        if dts is None or n == 0:
            return  # (no step to check: the shards refuse the run)
        nailed = np.zeros(n, dtype=bool)
        if self.builder._nails:
            nailed[np.concatenate(self.builder._nails)] = True
        gravity = self.vary.get("gravity")
        if gravity is None:
            gs = [a for a in (f.constant_acceleration() for f in self.builder._forces) if a is not None]
            gravity = np.broadcast_to(np.sum(gs, axis=0) if gs else np.zeros(3), (W, 3))
        x, v = self.positions().reshape(W * n, 3), self.velocities().reshape(W * n, 3)
        rows = np.repeat(np.arange(W), n)  # (a particle row per world's particle: no loop over worlds)
        try:
            validate.step_resolution(x, v, np.tile(~nailed, W), dts[rows], self._precision, gravity[rows],
                                     opt_out=None)
        except SceneError as e:
            w, k = divmod(e.item[1], n)
            try:  # (the world alone: its particle's own index)
                validate.step_resolution(x[w * n:(w + 1) * n], v[w * n:(w + 1) * n], ~nailed, dts[w], self._precision,
                                         gravity[w], opt_out=None)
            except SceneError as in_world:
                raise SceneError(f"run: world {w}: {in_world}") from None
            raise

    def reset(self, mask) -> None:
        """The worlds of ``mask`` (bool [world_count] or world indices) back to their initial state
        (positions, velocities, time 0, step 0, watchdog cleared); the others are untouched."""
        self._motion_checked.clear()
        mask = self._mask(mask)
        for k, s in enumerate(self.shards):
            s.reset(mask[self.offsets[k]:self.offsets[k + 1]])

    def set(self, key: str, values) -> None:
        """Updates a parameter varied at build for every world (as ``vary``; between runs)."""
        if key not in self.vary:  # (the shards refuse it too, Ray's among them; checked here before any change)
            raise SceneError(f"batch.set({key!r}): the batch was built without varying {key!r} (its kernels read the "
                             f"template's value); build it with vary={{{key!r}: ...}}")
        checked = parse_vary({key: values}, self.world_count, self.builder)[key]
        self._motion_checked.clear()
        for k, s in enumerate(self.shards):
            s.set(key, checked[self.offsets[k]:self.offsets[k + 1]])
        self.vary[key] = checked  # (kept first, a refused key stayed here: max_stable_dt, world_builder used it)

    # --- results ----------------------------------------------------------------------------------

    def _all(self, what: str) -> np.ndarray:
        return np.concatenate([getattr(s, what)() for s in self.shards])

    def positions(self, i: int | None = None) -> np.ndarray:
        """Positions [m] of world ``i``, shape (P, 3) (None: all, shape (N, P, 3))."""
        if i is None:
            return self._all("positions")
        s, j = self._locate(i)
        return s.positions()[j]

    def velocities(self, i: int | None = None) -> np.ndarray:
        """Velocities [m/s] of world ``i``, shape (P, 3) (None: all, shape (N, P, 3))."""
        if i is None:
            return self._all("velocities")
        s, j = self._locate(i)
        return s.velocities()[j]

    def times(self) -> np.ndarray:
        """Simulated time [s] of each world, shape (N,) (a frozen world's stops)."""
        return self._all("clocks")[:, 0]

    def step_counts(self) -> np.ndarray:
        """Steps taken by each world, shape (N,)."""
        return self._all("clocks")[:, 1].astype(np.int64)

    def internal_steps(self) -> np.ndarray:
        """Accepted and rejected internal steps of each world's adaptive (rk45) steps since its
        last reset, shape (N, 2): each world takes its own."""
        return self._all("internal_counts")

    def iterations(self) -> np.ndarray:
        """CG iterations of each world's implicit-euler steps since the batch was made, shape (N,)
        int64: each world's solves stop at their own convergence."""
        return self._all("iterations")

    def blown_up(self) -> np.ndarray:
        """Indices of the worlds stopped by the watchdog (frozen at their last good state)."""
        return np.concatenate([s.blown_up() + self.offsets[k] for k, s in enumerate(self.shards)]).astype(np.int64)

    def failure(self, i: int) -> InstabilityError | None:
        """World ``i``'s blow-up as an InstabilityError (step, time, particle; not raised), or None."""
        s, j = self._locate(i)
        got = s.failure(j)  # (its message names the batch's world i)
        if got is not None:
            got.world = i
        return got

    def diagnostics(self) -> np.ndarray:
        """Per world [kinetic, gravity, spring energy [J], largest |strain|, largest speed [m/s]],
        shape (N, 5) float64: one device thread a world sums its particles and springs in index
        order (deterministic); only this table leaves the device."""
        return np.concatenate([s.diagnostics() for s in self.shards])

    def other_potentials(self) -> np.ndarray:
        """Each world's potential energy [J] of the forces :meth:`energies` leaves out (angle springs,
        attractors), shape (N,): ``energies()["total"] + other_potentials()`` is each world's mechanical
        energy, as ``system.energy()`` of the world run alone."""
        return np.concatenate([s.other_potentials() for s in self.shards])

    def energies(self) -> dict:
        """Per-world energies [J], each shape (N,), float64: ``kinetic`` (free particles),
        ``gravity``, ``springs`` (the Springs force), ``total`` (their sum; other forces' potentials
        are not included: :meth:`other_potentials`)."""
        d = self.diagnostics()
        return {"kinetic": d[:, 0], "gravity": d[:, 1], "springs": d[:, 2], "total": d[:, 0] + d[:, 1] + d[:, 2]}

    def max_strain(self) -> np.ndarray:
        """Each world's largest |strain| (|l| - r) / r over its springs (rest > 0), shape (N,)."""
        return self.diagnostics()[:, 3]

    def max_speed(self) -> np.ndarray:
        """Each world's largest particle speed [m/s], shape (N,)."""
        return self.diagnostics()[:, 4]

    def max_stable_dt(self, solver) -> np.ndarray:
        """Each world's estimated largest stable step [s] for ``solver`` (a name or object), shape
        (N,), from its current parameters (the solo ``system.max_stable_dt`` bounds, recomputed per
        world: Gershgorin over its scaled stiffness, damping and masses)."""
        if isinstance(solver, str):
            from .solvers import make_solver

            solver = make_solver(solver)
        from .forces import Drag, Springs

        t = self._diagnostics()
        W, n = self.world_count, self.particle_count
        free = ~t.nailed
        m = t.masses[None, :] * self.vary["mass_scale"][:, None] if "mass_scale" in self.vary else \
            np.broadcast_to(t.masses, (W, n))
        stiff, damp, viscous = np.zeros((W, n)), np.zeros((W, n)), np.zeros((W, n))
        ratios = [np.full(W, np.inf)]
        rows = np.arange(W)[:, None]
        for force in t.forces:
            if isinstance(force, Springs):
                ks = force.stiffness[None, :] * self._scales(force, "stiffness_scale")
                kd = force.damping[None, :] * self._scales(force, "damping_scale")
                for end in (0, 1):
                    np.add.at(stiff, (rows, force.ends[None, :, end]), ks)
                    np.add.at(damp, (rows, force.ends[None, :, end]), 2.0 * kd)
                # kd / ks over each world's elastic springs (its scaled ks > 0: a spring scaled to 0 is
                # none, as in the solo bound; 0 / 0 was NaN, read as an undamped world)
                elastic = ks > 0
                ratios.append(np.min(np.divide(kd, ks, out=np.full(ks.shape, np.inf), where=elastic), axis=1,
                                     initial=np.inf))
                continue
            k = self.vary["drag"][:, None] if isinstance(force, Drag) and "drag" in self.vary else None
            for total, method in ((stiff, "stiffness_bound"), (damp, "damping_bound"), (viscous, "viscous_damping")):
                got = getattr(force, method)(t)
                if got is not None:
                    total += np.broadcast_to(k, (W, n)) if k is not None and method != "stiffness_bound" else got
            r = force.stiffness_damping_ratio(t)
            if r is not None:
                ratios.append(np.full(W, r))
        ratio = np.min(np.stack(ratios), axis=0)
        ratio = np.where(np.isfinite(ratio), ratio, 0.0)
        if not free.any():
            return np.array([solver.max_stable_dt(_Bounds(0.0, 0.0, (0.0, 0.0))) for _ in range(W)])
        omega = np.sqrt(np.max(2.0 * stiff[:, free] / m[:, free], axis=1))
        rate = np.max(damp[:, free] / m[:, free], axis=1)
        floor = np.min(viscous[:, free] / m[:, free], axis=1)
        return np.array([float(solver.max_stable_dt(_Bounds(omega[w], rate[w], (floor[w], ratio[w]))))
                         for w in range(W)])

    def _diagnostics(self):
        """The template built on the CPU in float64 (for the per-world bounds), made once."""
        if getattr(self, "_template", None) is None:
            self._template = self.builder.build(device="cpu", precision="float64")
        return self._template

    def _scales(self, springs, base: str) -> np.ndarray:
        """Per-world, per-spring factor of ``base`` (stiffness_scale or damping_scale), shape (W, M)."""
        out = np.ones((self.world_count, springs.spring_count))
        if base in self.vary:
            out = out * self.vary[base][:, None]
        fams = self.builder.spring_families()
        for key in self.vary:
            head, _, fam = key.partition(".")
            if head == base and fam:
                member = np.zeros(springs.spring_count, dtype=bool)
                member[fams[fam]] = True
                out = np.where(member[None, :], out * self.vary[key][:, None], out)
        return out

    def world_builder(self, i: int):
        """World ``i`` as a scene of its own (a Builder with its varied values), and its dt (or None):
        run alone, it gives the bits of world ``i`` in the batch."""
        from .colliders import Planes
        from .forces import Drag, Gravity

        s, j = self._locate(i)
        b = copy.deepcopy(self.builder)
        vary = {k: v[i] for k, v in self.vary.items()}
        fams = b.spring_families()
        for base, lists in (("stiffness_scale", b._spring_ks), ("damping_scale", b._spring_kd)):
            keys = [k for k in vary if k.partition(".")[0] == base]
            if not keys:
                continue
            values = np.concatenate(lists) if lists else np.zeros(0)
            factor = np.ones(len(values))
            if base in vary:
                factor = factor * vary[base]
            for key in keys:
                fam = key.partition(".")[2]
                if fam:
                    member = np.zeros(len(values), dtype=bool)
                    member[fams[fam]] = True
                    factor = np.where(member, factor * vary[key], factor)
            lists[:] = [values * factor]
            for name in ("_spring_ends", "_spring_rest"):
                parts = getattr(b, name)
                parts[:] = [np.concatenate(parts)]
        if "mass_scale" in vary:
            b._mass = [np.concatenate(b._mass) * vary["mass_scale"]]
        if "x0" in vary or "v0" in vary:
            b._pos = [vary["x0"]] if "x0" in vary else [np.concatenate(b._pos)]
            b._vel = [vary["v0"]] if "v0" in vary else [np.concatenate(b._vel)]
            b._mass = [np.concatenate(b._mass)]
        for f in b._forces:
            if isinstance(f, Gravity) and "gravity" in vary:
                f.g = np.array(vary["gravity"], dtype=np.float64)
            if isinstance(f, Drag) and "drag" in vary:
                f.k = float(vary["drag"])
        for c in b._colliders:
            if isinstance(c, Planes):
                for key in ("restitution", "friction"):
                    if key in vary:
                        setattr(c, key, np.full(len(getattr(c, key)), float(vary[key])))
        return b, (float(vary["dt"]) if "dt" in vary else None)
