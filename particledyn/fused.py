"""The fast path's building blocks: force and collider terms, composed into generated code.

A force (or collider) supplies its physics once, as ``@wp.func`` terms; its own reference kernel
(the Witkin loop's "accumulate" phase) and the fused kernels generated per (force set, solver,
precision) both call the same functions, so no force law exists twice.

A :class:`Term` is one such function with the model parameters it needs. The generated code
calls ``term.func(<params in order>, <the kind's state arguments>)``; the state arguments of each
kind are fixed:

- ``"particle"``: ``(i: int, x: array(vec3), v: array(vec3), xi: vec3, vi: vec3, m: scalar, t: scalar)``
  returns the force [N] on particle ``i`` (``x``, ``v`` are the whole state being evaluated,
  ``xi``, ``vi`` its own entries, ``m`` its mass, ``t`` the time).
- ``"contact"``: ``(i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar)`` returns the
  force after the collider's contact forces (Witkin's F' = F_T; friction acts in the response).
- ``"respond"``: ``(i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar, dt: scalar)``
  returns ``(x, v)`` after the collider's response to a step of ``dt`` that started at ``(x0, v0)``
  with applied (non-contact) acceleration ``a0``.
- A contact or respond term made with ``timed=True`` (a moving shape) also takes ``t: scalar`` last:
  the evaluation's time (contact) or the step's start (respond).
- ``"scatter"`` (CPU kernels, whose launches run one thread at a time, in order): ``(e: int,
  x: array(vec3), v: array(vec3), t: scalar, f: array(vec3))`` adds element ``e``'s forces into
  ``f``; ``count`` elements. A force with a scatter term computes each element once there, where
  a per-particle gather computes each pair twice.

:func:`compose` turns a system's forces and colliders into a :class:`Composition`: one Warp
struct type holding every term's parameters and four generated functions (``particle_force``,
``contact``, ``respond``, ``scatter``) that call the terms in the system's force order. The
fused solver kernels (``kernels/solvers/*.py``) take the struct and call those functions, so a
solver kernel is written once and generated for each scene: what a scene does not have is not in its
kernel. Generated code is cached by its source text and the identity of the term functions, so
systems with the same kinds of forces share compiled kernels.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import warp as wp

from .kernels import fused as fused_kernels
from .kernels.modules import one_module

__all__ = ["Param", "Term", "Composition", "compose", "NotFusable", "generate", "term_fields", "annotation",
           "term_kernel", "FusedDerivative", "row_fields"]


class NotFusable(Exception):
    """The scene has a part (a collider without fused terms) that the fast path cannot compose."""


@dataclass(frozen=True)
class Param:
    """One model parameter of a term: a name, the Warp type of the generated argument, a value.

    Args:
        name: An identifier, unique within its term.
        dtype: The Warp type of the argument: an array type (``wp.array(dtype=wp.int32)``), a
            scalar (``wp.float32``, ``wp.int32``) or a vector type (``wp.vec3f``).
        value: The device array or the value passed.
    """

    name: str
    dtype: object
    value: object


@dataclass(frozen=True)
class Term:
    """A ``@wp.func`` of one of the kinds above and the parameters it takes first."""

    func: object
    params: tuple = field(default_factory=tuple)
    kind: str = "particle"
    count: int = 0
    timed: bool = False  # the term takes t after the kind's state arguments
    max_registers: int = 0  # > 0: a cap on the CUDA registers a thread of the fused kernels holding it may use


_STATE_ARGS = {
    "particle": "i, x, v, xi, vi, m, t",
    "contact": "i, xi, vi, f, inv_m, free",
    "respond": "i, x0, v0, a0, xi, vi, free, dt",
    "scatter": "e, x, v, t, f",  # called as scatter(F, k, e, ...): the k-th scatter term's element e
}


@dataclass
class Composition:
    """The generated code of one system's force and collider set.

    Attributes:
        struct: The Warp struct type holding every term's parameters.
        value: An instance of ``struct`` filled with this system's arrays and values.
        particle_force, contact, respond, scatter: Generated ``@wp.func`` s taking the struct first:
            ``particle_force(F, i, x, v, xi, vi, m, t, f0) -> vec3`` (``f0`` plus the particle terms,
            added in the system's force order),
            ``contact(F, i, xi, vi, f, inv_m, free, t) -> vec3``,
            ``respond(F, i, x0, v0, a0, xi, vi, free, dt, t) -> (vec3, vec3)``,
            ``scatter(F, k, e, x, v, t, f)`` (adds element ``e`` of the ``k``-th scatter term into
            ``f``; a CPU launch per term runs it over ``scatter_counts[k]`` elements, term after term
            in the force order, so the sums are the reference gather's, in the same order).
        has_contact, has_respond, has_scatter: Whether the scene has terms of that kind (the
            kernels leave the calls out otherwise).
        external: Forces without fused terms: the fast path calls their ``apply`` into an extra
            force array before each evaluation.
        key: Identifies the generated code (equal keys share compiled kernels).
        source: The generated Python source (for reading and debugging).
        max_registers: The smallest ``Term.max_registers`` cap of its terms (0: none): the fused kernels'
            ``cuda_max_registers`` (a thread's registers bound the threads a GPU runs at once).
        staged_size, stage, particle_force_staged: A batch's small tables of its particle terms
            (particledyn.batch.compose_batch; the shared-memory symplectic step's): their scalar count (0:
            none, the two functions None), ``stage(F, w, base, j, threads) -> T`` (thread j of ``threads``
            copies its share of world w's tables to the address ``base``, T their views there) and
            ``particle_force_staged(F, T, w, i, x, v, xi, vi, m, t, f0)`` (particle_force reading them
            from T).
    """

    struct: type
    value: object
    particle_force: object
    contact: object
    respond: object
    scatter: object
    has_contact: bool
    has_respond: bool
    has_scatter: bool
    scatter_counts: list
    external: list
    key: str
    source: str
    max_registers: int = 0  # the terms' smallest cap (0: none), put on the fused kernels (kernels/fused.py)
    staged_size: int = 0
    stage: object = None
    particle_force_staged: object = None


_generated: dict = {}


def annotation(dtype, names: dict) -> str:
    """The source text of a Warp type, registering it in the generated code's namespace ``names``."""
    if isinstance(dtype, wp.array):
        name = f"T{len(names)}"
        names[name] = dtype.dtype
        return f"wp.array(dtype={name}, ndim={dtype.ndim})"
    for k, v in names.items():
        if v is dtype:
            return k
    name = f"T{len(names)}"
    names[name] = dtype
    return name


def term_fields(k: int, term: Term, types: dict, struct: str) -> tuple[list, list, list]:
    """Term ``k``'s parameters as generated struct fields: (field lines ``t{k}_{name}: type``, (field
    name, value) pairs, the call's arguments ``{struct}.t{k}_{name}``)."""
    fields, values, args = [], [], []
    for prm in term.params:
        fields.append(f"    t{k}_{prm.name}: {annotation(prm.dtype, types)}")
        values.append((f"t{k}_{prm.name}", prm.value))
        args.append(f"{struct}.t{k}_{prm.name}")
    return fields, values, args


def generate(source: str, names: tuple, funcs: dict, types: dict, tag: str) -> tuple:
    """Compiles generated code once per content: ``source`` defines the struct ``names[0]`` and the
    functions ``names[1:]``, calling ``funcs`` (name -> Warp function) with ``types`` in scope.
    Returns (digest, the struct, the functions). Named by content (stable from run to run, so Warp's
    kernel cache on disk finds them again); the same source over other function objects (a user's
    field redefined) gets a suffix; each generation unique names, so Warp keys them apart."""
    digest = content_digest(source, funcs, types)
    objects = tuple(sorted((k, id(v)) for k, v in funcs.items()))
    variants = _generated.setdefault((tag, digest), [])
    made = next((m for m in variants if m[0] == objects), None)
    if made is None:
        if variants:
            digest = f"{digest}_{len(variants)}"
        made = (objects, funcs, digest) + fused_kernels.compile_generated(
            source, names[1:], digest, {**types, **funcs}, tag, struct=names[0])
        variants.append(made)
    return made[2:]


def content_digest(source: str, funcs: dict, types: dict) -> str:
    """The name of generated code by its content: the source, the functions it calls (by name) and
    the types in its scope (a Warp struct by its fields, not by its address), the same in every process."""
    identity = (source, tuple(sorted((k, _identity(v)) for k, v in funcs.items())),
                tuple(sorted((k, _type_name(v)) for k, v in types.items())))
    return hashlib.sha1(repr(identity).encode()).hexdigest()[:12]


def _type_name(t) -> str:
    """A type as the digest names it: a Warp struct by its native name (its key and a hash of its
    fields: a struct's repr holds its address, another in every process), any other type by its repr."""
    name = getattr(t, "native_name", None)
    return name if isinstance(name, str) else repr(t)


def _identity(func) -> tuple:
    """A Warp function's name, and those of the functions and types its closure holds (for the
    user field terms that wrap a user's function)."""
    python = getattr(func, "func", None)
    cells = getattr(python, "__closure__", None) or ()
    inner = []
    for cell in cells:
        c = cell.cell_contents
        inner.append(_identity(c) if isinstance(c, wp.Function) else _type_name(c))
    return (getattr(python, "__module__", ""), getattr(func, "key", repr(func)), tuple(inner))


#: Per kind of term: the state arguments of its reference kernel, those it calls the term with, and
#: the accumulator's element type.
_ACCUMULATE = {
    "particle": ("x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), m: wp.array(dtype=scalar), t: scalar",
                 "i, x, v, x[i], v[i], m[i], t", "vec3"),
    "jacobian_product": ("x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), p: wp.array(dtype=vec3), kx: scalar,"
                         " kv: scalar", "i, x, v, p, x[i], v[i], p[i], kx, kv", "vec3"),
    "jacobian_diagonal": ("x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), kx: scalar, kv: scalar",
                          "i, x, v, x[i], v[i], kx, kv", "mat33"),
}


def term_kernel(term: Term, precision) -> tuple:
    """The reference kernel of one term, one thread per particle: ``out_i += term(params, i, state)``
    (Witkin's "accumulate" for a ``"particle"`` term; the Jacobian's product or diagonal blocks for a
    ``"jacobian_product"`` / ``"jacobian_diagonal"`` term), generated from the term, so the reference
    path calls the fast path's own function.

    The kernel takes the struct of the term's parameters first, then the kind's state: ``(x, v,
    mass, t)``, ``(x, v, p, kx, kv)`` or ``(x, v, kx, kv)``, then ``out``.

    Returns:
        (kernel, the parameter struct filled with the term's values).
    """
    if term.kind not in _ACCUMULATE:
        raise ValueError(f"term {term.func} of kind {term.kind!r} has no reference kernel")
    state, call, acc = _ACCUMULATE[term.kind]
    types: dict = {"vec3": precision.vec3, "scalar": precision.scalar, "mat33": precision.mat33}
    fields, values, args = term_fields(0, term, types, "P")
    source = (f"@wp.struct\nclass Params:\n{chr(10).join(fields) or '    unused: int'}\n\n\n"
              f"@wp.kernel(enable_backward=False)\n"
              f"def accumulate(P: Params, {state}, out: wp.array(dtype={acc})):\n"
              f"    i = wp.tid()\n"
              f"    out[i] = out[i] + term0({', '.join(args + [call])})\n")
    _, struct, kernel = generate(source, ("Params", "accumulate"), {"term0": term.func}, types, "reference")
    value = struct()
    for name, v in values:
        setattr(value, name, v)
    return kernel, value


def compose(system) -> Composition:
    """Generates (or reuses) the fused code for ``system``'s forces and colliders."""
    p = system.precision
    terms: list[Term] = []
    external = []
    for force in system.forces:
        got = force.fused_terms(system)
        if got is None:
            external.append(force)
        else:
            terms += list(got)
    for collider in system.colliders:
        got = collider.fused_terms(system)
        if got is None:
            raise NotFusable(f"collider {collider!r} has no fused terms")
        terms += list(got.values()) if isinstance(got, dict) else list(got)

    types: dict = {"vec3": p.vec3, "scalar": p.scalar}
    funcs: dict = {}
    fields, values = [], []
    calls = {kind: [] for kind in _STATE_ARGS}
    scatter_counts = []
    for k, term in enumerate(terms):
        if term.kind not in _STATE_ARGS:
            raise ValueError(f"term {term.func} has unknown kind {term.kind!r}")
        fname = f"term{k}"
        funcs[fname] = term.func
        f_lines, f_values, args = term_fields(k, term, types, "F")
        fields += f_lines
        values += f_values
        if term.kind == "scatter":
            scatter_counts.append(int(term.count))
        state = _STATE_ARGS[term.kind] + (", t" if term.timed else "")
        calls[term.kind].append((fname, ", ".join(args + [state]), k))

    def body(kind: str) -> str:
        if kind == "particle":
            lines = [f"    f = f + {fn}({a})" for fn, a, _ in calls[kind]]
            return "    f = f0\n" + "".join(line + "\n" for line in lines) + "    return f\n"
        if kind == "contact":
            lines = [f"    f = {fn}({a})" for fn, a, _ in calls[kind]]
            return "".join(line + "\n" for line in lines) + "    return f\n"
        if kind == "respond":
            lines = [f"    xi, vi = {fn}({a})" for fn, a, _ in calls[kind]]
            return "".join(line + "\n" for line in lines) + "    return xi, vi\n"
        lines = [f"    if k == {j}:\n        {fn}({a})" for j, (fn, a, _) in enumerate(calls[kind])]
        return "".join(line + "\n" for line in lines) + "    return 0\n"

    arrays = "x: wp.array(dtype=vec3), v: wp.array(dtype=vec3)"
    template = (
        "@wp.struct\nclass Forces:\n{fields}\n\n\n"
        "@wp.func\ndef particle_force(F: Forces, i: int, {arrays}, xi: vec3, vi: vec3, m: scalar, t: scalar, f0: vec3):\n"
        "{particle}\n\n"
        "@wp.func\ndef contact(F: Forces, i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar,"
        " t: scalar):\n"
        "{contact}\n\n"
        "@wp.func\ndef respond(F: Forces, i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar,"
        " dt: scalar, t: scalar):\n"
        "{respond}\n\n"
        "@wp.func\ndef scatter(F: Forces, k: int, e: int, {arrays}, t: scalar, f: wp.array(dtype=vec3)):\n"
        "{scatter}"
    )
    source = template.format(fields="\n".join(fields) or "    unused: int", arrays=arrays,
                             particle=body("particle"), contact=body("contact"), respond=body("respond"),
                             scatter=body("scatter"))
    cap = min((t.max_registers for t in terms if t.max_registers > 0), default=0)
    if cap:  # (code of its own: kernels that share generated code share compiled modules, and their options)
        source = f"# cuda_max_registers {cap}\n" + source
    digest, struct, particle_force, contact, respond, scatter = generate(
        source, ("Forces", "particle_force", "contact", "respond", "scatter"), funcs, types, "fused")
    value = struct()
    for name, v in values:
        setattr(value, name, v)
    return Composition(struct=struct, value=value, particle_force=particle_force, contact=contact,
                       respond=respond, scatter=scatter, has_contact=bool(calls["contact"]),
                       has_respond=bool(calls["respond"]), has_scatter=bool(calls["scatter"]),
                       scatter_counts=scatter_counts,
                       external=external, key=digest, source=source, max_registers=cap)


class FusedDerivative:
    """The fast path's Deriv Eval on one system: the same [v, f/m] as ``system.deriv_eval``, from one
    kernel generated for the scene's forces and colliders (kernels/fused.py's
    ``make_derivative_kernel``), reading x and v once; on the CPU one more launch first (the
    springs' scatter pass). ``system.derivative`` calls it; made once per composition.

    Args:
        system: The particle system.
        comp: Its composition (:func:`compose`).
    """

    def __init__(self, system, comp: Composition):
        kernels = fused_kernels  # (the fused derivative's kernels)
        self.system, self.comp = system, comp
        cpu = system.device.is_cpu
        ev = kernels.evaluation(comp, system.precision, cpu)
        scatters = cpu and comp.has_scatter
        n, p, dev = system.particle_count, system.precision, system.device
        with one_module("derivative", ev.key):  # (its kernels, made together: one module)
            self.kernel = kernels.cached_kernel(kernels.make_derivative_kernel, ev)
            self.scatter = kernels.cached_kernel(kernels.make_scatter_at_kernel, ev) if scatters else None
        #: The CPU's scatter accumulator, shape [particle_count] of vec3 (else [1]).
        self.acc = wp.zeros(n if scatters else 1, dtype=p.vec3, device=dev)
        #: The forces without fused terms, applied into it before each evaluation (else [1]).
        self.ext = wp.zeros(n if comp.external else 1, dtype=p.vec3, device=dev)
        #: The time [s] the CPU's kernels read (float64 [1]).
        self.clock = wp.zeros(1, dtype=wp.float64, device=dev)
        #: (x.ptr, out.ptr) -> the recorded evaluation there, a function of the time t [s].
        self.launches: dict = {}

    def __call__(self, x: wp.array, v: wp.array, t: float, xdot: wp.array, vdot: wp.array) -> None:
        """[xdot, vdot] = [v, f/m] at (x, v) and time t [s] (vec3 arrays of shape [particle_count])."""
        key = (x.ptr, xdot.ptr)
        evaluate = self.launches.get(key)
        if evaluate is None:
            if len(self.launches) > 64:
                self.launches.clear()
            evaluate = self.launches[key] = self.record(x, v, xdot, vdot)
        for force in self.system.forces:  # what keeps a force's own structures valid (self-contact's grid)
            for launch in force.prepare(self.system, x, v):
                launch()
        if self.comp.external:
            self.ext.zero_()
            for force in self.comp.external:
                force.apply(self.system, x, v, t, self.ext)
        evaluate(t)

    def record(self, x: wp.array, v: wp.array, xdot: wp.array, vdot: wp.array):
        """The fused derivative's launches at (x, v) into (xdot, vdot), as a function of the time t [s].

        On the CPU the launches are captured once in a Warp CPU graph and replayed (one native call:
        no Python per launch, ~15 us less per call at 32 x 32); the kernels read the time from a clock
        array that the host writes before each replay (inside a caller's own capture, a launch that
        writes it is recorded first, so the caller's graph replays this call's time). Elsewhere the
        recorded launches, t set on each.
        """
        kernels = fused_kernels
        system, comp, clock = self.system, self.comp, self.clock
        dev, t0 = system.device, system.scalar(0.0)
        launches = []
        if self.scatter is not None:
            for k, count in enumerate(comp.scatter_counts):
                launches.append(wp.launch(self.scatter, dim=count, inputs=[comp.value, k, x, v, clock, self.acc],
                                          device=dev, record_cmd=True))
        main = wp.launch(self.kernel, dim=system.particle_count,
                         inputs=[comp.value, system.mass, system.inv_mass, system.free, x, v, t0, clock, self.ext,
                                 self.acc, xdot, vdot], device=dev, record_cmd=True)
        launches.append(main)

        if not dev.is_cpu:
            def evaluate(t):
                main.set_param_by_name("t", system.scalar(t))
                for launch in launches:
                    launch.launch()

            evaluate.launches = launches  # (for benchmarks/cpu_cost.py: each kernel alone)
            return evaluate

        host_clock, graph = clock.numpy(), []  # (a view of the CPU array, not a copy)

        def evaluate(t):
            if dev.is_capturing:  # a caller's capture: the time and the launches recorded into it
                wp.launch(kernels.set_time, dim=1, inputs=[clock, wp.float64(t)], device=dev)
                for launch in launches:
                    launch.launch()
                return
            if not graph:
                with wp.ScopedCapture(device=dev, force_module_load=False) as capture:
                    for launch in launches:
                        launch.launch()
                graph.append(capture.graph)
            host_clock[0] = t
            wp.capture_launch(graph[0])

        evaluate.launches = launches
        return evaluate


def row_fields(k: int, part, term, types: dict, struct: str, rows) -> tuple[list, list, list]:
    """Term ``k``'s parameters as fields of a batch's generated struct (:func:`term_fields`' form): a parameter ``rows(part, param)`` gives as a 2-D array [worlds, ...] is passed as its row
    ``{struct}.t{k}_{name}[w]``; a 1-D array there replaces the template's value for all worlds."""
    fields, values, args = [], [], []
    for prm in term.params:
        row = rows(part, prm)
        name = f"t{k}_{prm.name}"
        if row is None or row.ndim == 1:  # the template's value, or a shared replacement
            given = prm.value if row is None else row
            dtype = prm.dtype if row is None else wp.array(dtype=row.dtype)
            fields.append(f"    {name}: {annotation(dtype, types)}")
            values.append((name, given))
            args.append(f"{struct}.{name}")
        else:
            fields.append(f"    {name}: {annotation(wp.array(dtype=row.dtype, ndim=2), types)}")
            values.append((name, row))
            args.append(f"{struct}.{name}[w]")
    return fields, values, args
