"""The fused kernels' shared pieces (particledyn/stepper.py, particledyn/fused.py): what every fused kernel calls.

A fused solver kernel is written once in ``kernels/solvers/<solver>.py`` as a factory over a
:class:`particledyn.fused.Composition` (the scene's generated force, contact and response
functions); :func:`make_evaluation` gives it the functions below, made for the scene:

- ``applied(F, i, x, v, m, t, ext, acc)``: the force [N] on particle i from the force objects (no
  contact forces): what the CPU's scatter pass put into ``acc``, plus the external forces ``ext``,
  plus the particle terms;
- ``contact(F, i, xi, vi, f, inv_m, free, t)``: the force after the colliders' contact forces at t;
- ``respond(F, i, x0, v0, a0, xi, vi, free, dt, t)``: the colliders' response after a step from t;
- ``world_applied``, ``world_contact``, ``world_respond``, ``row``, ``store_checked``: the same with a world
  index (unused), the batched evaluation's (kernels/batch.py) calling form, for the per-particle functions
  that a solo and a batched kernel share (kernels/solvers/symplectic.py's Verlet steps, the implicit start);
- on the CPU, :func:`make_scatter_kernel`'s pass runs before each evaluation (one launch per
  scatter term over its elements: each spring computed once).

Simulated time and the step counter live on the device in a ``clock`` array (float64: time [s],
step), double-buffered with the state; the watchdog raises a flag (step, particle) that the host
reads every few steps, and once it is raised every later launch does nothing, so the state
before the bad step stays intact for the host to restore.
"""

import hashlib
import itertools
import linecache
from typing import Any

import warp as wp

from . import modules
from .modules import factory_kernel
from .signatures import named
# (the fused kernels' watchdog: the system's own criterion)
from .watchdog import NO_BLOWUP, blew_up, raise_flag, store_checked, store_world_checked  # noqa: F401

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: Module options of the fused kernels (a group's module, kernels/modules.py, or their own): forward
#: only, -O3 on the CPU.
KERNEL_OPTIONS = modules.KERNEL_OPTIONS


_serial = itertools.count()


# --- one system's and a batch's rows, for the per-particle functions that the solo and batched kernels share:
# (w, i) names element i of world w; one system's arrays are 1-D (w unused), a batch's [worlds, ...]


# a (one system's array: w unused)
@wp.func
def flat_row(a: wp.array(dtype=Any), w: int):
    return a


# a[w] (a batch's row w, a 1-D view)
@wp.func
def world_row(a: wp.array2d(dtype=Any), w: int):
    return a[w]


# store_checked(i, ...) with a world index (unused: one system), as store_world_checked
@wp.func
def flat_store_checked(w: int, i: int, x1: Any, v1: Any, limit: Any, clock: wp.array(dtype=wp.float64),
                       flag: wp.array(dtype=wp.int32), x_out: wp.array(dtype=Any), v_out: wp.array(dtype=Any)):
    store_checked(i, x1, v1, limit, clock, flag, x_out, v_out)


def compile_generated(source: str, funcs: tuple, digest: str, namespace: dict, tag: str, struct: str | None = None):
    """Compiles generated Warp code (the one home of source generation's last step).

    ``source`` defines the functions ``funcs`` (and the struct ``struct``); each is renamed
    ``{name}_{digest}`` (a function at its ``def``, the struct everywhere), the text registered with
    linecache (Warp reads a function's source back through ``inspect``) and executed with ``wp`` and
    ``namespace`` in scope. Returns the struct (if any) and the functions, in order.
    """
    named = source.replace(struct, f"{struct}_{digest}") if struct else source
    for name in funcs:
        named = named.replace(f"def {name}(", f"def {name}_{digest}(")
    filename = f"<particledyn-{tag}-{digest}-{next(_serial)}>"
    linecache.cache[filename] = (len(named), None, named.splitlines(True), filename)
    scope = {"wp": wp, **namespace, "__name__": f"particledyn.{tag}.generated_{digest}"}
    exec(compile(named, filename, "exec", dont_inherit=True), scope)
    return tuple(scope[f"{name}_{digest}"] for name in ((struct,) if struct else ()) + tuple(funcs))


def generated_functions(source: str, funcs: tuple, namespace: dict, tag: str, key) -> tuple:
    """:func:`compile_generated` named by ``key``'s content (stable from run to run: Warp's kernel cache
    on disk finds the kernels again), for generated code whose functions hold no outside objects beyond
    the module-level functions in ``namespace``."""
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:12]
    return compile_generated(source, funcs, digest, namespace, tag)


# clock_out = clock_in + (dt, 1 step)   (one thread: i == 0)
@wp.func
def advance_clock(clock_in: wp.array(dtype=wp.float64), dt: wp.float64, clock_out: wp.array(dtype=wp.float64)):
    clock_out[0] = clock_in[0] + dt
    clock_out[1] = clock_in[1] + wp.float64(1.0)


# The opening of a step's last launch: false once an earlier step blew up (the launch does nothing), else
# true, thread i == 0 advancing the clock (clock_out = clock_in + (dt, 1 step))
@wp.func
def step_goes_on(i: int, flag: wp.array(dtype=wp.int32), clock_in: wp.array(dtype=wp.float64), dt: wp.float64,
                 clock_out: wp.array(dtype=wp.float64)):
    if flag[0] != NO_BLOWUP:
        return False
    if i == 0:
        advance_clock(clock_in, dt, clock_out)
    return True


_discards: dict = {}


def discard_func(vec3, has_scatter: bool):
    """``discard(i, acc)``, made once per (vec3 type, scatter or not): a nailed particle's kernel branch
    skips ``applied``, so its scatter sum is dropped there instead (else it would carry every
    evaluation's forces into the first one after an unnail); nothing without a scatter pass."""
    key = (vec3, bool(has_scatter))
    got = _discards.get(key)
    if got is None:
        # acc[i] = 0 (where the CPU's scatter pass wrote it)
        @wp.func
        def discard(i: int, acc: wp.array(dtype=vec3)):
            if wp.static(has_scatter):
                acc[i] = vec3()
            return 0

        got = _discards[key] = discard
    return got


class Evaluation:
    """The functions made for the scene that a fused solver kernel calls (see the module docstring).

    Attributes:
        comp: The composition it was made for; ``F`` in the kernels is ``comp.struct`` (each system
            passes its own ``comp.value``).
        vec3, scalar: The precision's types.
        cpu: Whether the kernels run on the CPU: then the scatter terms run first, in their own
            launch (:func:`make_scatter_kernel`), into an accumulator the particle kernels read.
        has_external, has_contact, has_respond, has_scatter: What the scene has.
    """

    def __init__(self, comp, precision, cpu: bool):
        self.comp = comp
        self.vec3, self.scalar = precision.vec3, precision.scalar
        self.cpu = cpu
        self.has_external = bool(comp.external)
        self.has_contact, self.has_respond, self.has_scatter = comp.has_contact, comp.has_respond, comp.has_scatter
        self.key = (comp.key, precision.name, cpu, self.has_external, getattr(comp, "max_registers", 0))
        S, vec3, scalar = comp.struct, self.vec3, self.scalar
        particle_force, contact_fn, respond_fn = comp.particle_force, comp.contact, comp.respond
        has_contact, has_respond, has_external = self.has_contact, self.has_respond, self.has_external
        has_scatter = cpu and self.has_scatter

        # The force from the force objects on particle i (no contact forces), after what the CPU's
        # scatter pass put into acc[i] (reset to 0 for the next evaluation) and the external forces.
        @wp.func
        def applied(F: S, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), m: scalar, t: scalar,
                    ext: wp.array(dtype=vec3), acc: wp.array(dtype=vec3)):
            pre = vec3()
            if wp.static(has_scatter):
                pre = acc[i]
                acc[i] = vec3()
            if wp.static(has_external):
                pre = pre + ext[i]
            return particle_force(F, i, x, v, x[i], v[i], m, t, pre)

        @wp.func
        def contact(F: S, i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar, t: scalar):
            if wp.static(has_contact):
                return contact_fn(F, i, xi, vi, f, inv_m, free, t)
            return f

        @wp.func
        def respond(F: S, i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar, dt: scalar,
                    t: scalar):
            if wp.static(has_respond):
                return respond_fn(F, i, x0, v0, a0, xi, vi, free, dt, t)
            return xi, vi

        discard = discard_func(vec3, has_scatter)

        # [xdot, vdot]_i = [v_i, F'_i / m_i] at (x, v) and t: the force objects' forces after the
        # colliders' contact forces; a nailed particle's is exactly 0 (its scatter sum dropped)
        @wp.func
        def derivative(F: S, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), mass: wp.array(dtype=scalar),
                       inv_mass: wp.array(dtype=scalar), free: wp.array(dtype=scalar), t: scalar,
                       ext: wp.array(dtype=vec3), acc: wp.array(dtype=vec3)):
            if free[i] == scalar(0.0):
                discard(i, acc)
                return vec3(), vec3()
            f0 = applied(F, i, x, v, mass[i], t, ext, acc)
            return v[i], contact(F, i, x[i], v[i], f0, inv_mass[i], free[i], t) * inv_mass[i]

        # applied, contact and respond with a world index w (unused: one system), as the batched
        # evaluation's: the per-particle functions that a solo and a batched kernel share call these
        @wp.func
        def world_applied(F: S, w: int, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), m: scalar,
                          t: scalar, ext: wp.array(dtype=vec3), acc: wp.array(dtype=vec3)):
            return applied(F, i, x, v, m, t, ext, acc)

        # contact(F, i, ...) of world w (unused)
        @wp.func
        def world_contact(F: S, w: int, i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar, t: scalar):
            return contact(F, i, xi, vi, f, inv_m, free, t)

        # respond(F, i, ...) of world w (unused)
        @wp.func
        def world_respond(F: S, w: int, i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar,
                          dt: scalar, t: scalar):
            return respond(F, i, x0, v0, a0, xi, vi, free, dt, t)

        self.applied, self.contact, self.respond, self.discard = applied, contact, respond, discard
        self.derivative = derivative
        #: Whether the functions take a world index (a batch's): False.
        self.world = False
        #: World w's row and the watchdog's store with a world index (unused), as a batch's: ``row(a, w)`` = a,
        #: ``store_checked(w, i, x1, v1, limit, clock, flag, x_out, v_out)``.
        self.row, self.store_checked = flat_row, flat_store_checked
        #: ``applied``, ``contact``, ``respond`` taking a world index after ``F`` (ignored), as
        #: kernels/batch.py's BatchEvaluation: ``world_applied(F, w, i, x, v, m, t, ext, acc)``.
        self.world_applied, self.world_contact, self.world_respond = world_applied, world_contact, world_respond
        #: The fused kernels' argument types by name (:func:`fused_arg_types`).
        self.arg_types = fused_arg_types(S, vec3, scalar)

    def kernel(self, *vocabularies: dict, **kernel_args):
        """``@factory_kernel(**kernel_args)`` for a fused kernel of this evaluation, its untyped
        arguments typed by name from :attr:`arg_types` (and ``vocabularies``: another family's names
        that the kernel shares, e.g. the PCG's)."""
        return typed_kernel({k: t for v in vocabularies for k, t in v.items()} | self.arg_types, **kernel_args)


#: A Runge-Kutta stage's vec3 arrays (solo and batched): the state y, the stage's arguments, the
#: weighted sums of the stages, the next stage's arguments.
STAGE_VECTORS = ("y_x", "y_v", "arg_x", "arg_v", "sum_x", "sum_v", "out_x", "out_v")


def typed_kernel(arg_types: dict, **kernel_args):
    """``@factory_kernel(**kernel_args)`` of a function whose untyped arguments take their types by name
    from ``arg_types`` (kernels/signatures.py's ``named``)."""
    typed, make = named(arg_types), factory_kernel(**kernel_args)
    return lambda func: make(typed(func))


#: The names of the fused kernels' per-particle vec3 arrays: the state in and out, the external
#: forces, the scatter pass's accumulator, the cached accelerations, a Runge-Kutta stage's state,
#: arguments, sums and outputs (the batched kernels' BATCH_VECTORS hold the same names).
FUSED_VECTORS = ("x", "v", "x_in", "v_in", "x_out", "v_out", "x_pred", "v_pred", "p", "ext", "acc", "a0", "a0_out",
                 "a_cache") + STAGE_VECTORS


def fused_arg_types(S, vec3, scalar) -> dict:
    """The vocabulary of the solvers' fused kernels (kernels/signatures.py's ``named``): each name one
    thing in every kernel that takes it. ``F``: the scene's struct; ``mass``, ``inv_mass``, ``free``
    per particle; the vec3 arrays of FUSED_VECTORS; ``clock*``: (time, step) in float64; ``flag*``: the
    watchdog's flags; ``h``, ``hh``: the step and its half, ``dt`` the step in float64; ``limit``: the
    watchdog's bound; ``kx``, ``kv``: a Jacobian product's factors; ``n``: the particle count."""
    return {"F": S, **dict.fromkeys(("mass", "inv_mass", "free"), wp.array(dtype=scalar)),
            **dict.fromkeys(FUSED_VECTORS, wp.array(dtype=vec3)),
            **dict.fromkeys(("clock", "clock_in", "clock_out"), wp.array(dtype=wp.float64)),
            **dict.fromkeys(("flag", "flags"), wp.array(dtype=wp.int32)),
            **dict.fromkeys(("h", "hh", "limit", "kx", "kv"), scalar), "dt": wp.float64, "n": int}


def make_scatter_kernel(ev: Evaluation):
    """The CPU's scatter pass: acc += the k-th scatter term's element e, at time clock + t_offset."""
    S, vec3, scalar, scatter = ev.comp.struct, ev.vec3, ev.scalar, ev.comp.scatter

    @factory_kernel()
    def scatter_forces(F: S, k: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3),
                       clock: wp.array(dtype=wp.float64), t_offset: wp.float64, flag: wp.array(dtype=wp.int32),
                       acc: wp.array(dtype=vec3)):
        e = wp.tid()
        if flag[0] != NO_BLOWUP:
            return
        scatter(F, k, e, x, v, scalar(clock[0] + t_offset), acc)

    return scatter_forces


def responding(kernel, calls_respond: bool = True):
    """Marks a fused kernel as one that calls the colliders' response (``Evaluation.respond``): the kernels a
    composition's register cap is put on (:func:`cached_kernel`). Returns the kernel."""
    kernel.calls_respond = bool(calls_respond)
    return kernel


def cached_kernel(factory, ev: Evaluation, *extra):
    """``factory(ev, *extra)``, made once per (factory, generated code, precision, device kind, register
    cap) in the open group of kernels (kernels/modules.py: their module; else alone); a composition's
    ``max_registers`` becomes the ``cuda_max_registers`` (CUDA only) of each kernel that calls the colliders'
    response (marked by :func:`responding`: the response's swept test sets a collider's registers; a cap on the
    kernels without it, which need fewer, makes ptxas use more: 64 -> 72 on sm_90, one block of 256 an SM less)."""
    cap = getattr(ev.comp, "max_registers", 0)

    def make():
        made = factory(ev, *extra)
        for kernel in made if isinstance(made, tuple) else (made,):
            if cap and getattr(kernel, "calls_respond", False) and "launch_bounds" not in kernel.options:
                kernel.options["cuda_max_registers"] = int(cap)
                kernel.module.mark_modified()
        return made

    return modules.made_once((factory.__module__, factory.__qualname__, ev.key, extra), make)


_evaluations: dict = {}


def evaluation(comp, precision, cpu: bool) -> Evaluation:
    """The :class:`Evaluation` of a composition, made once per generated code."""
    key = (comp.key, precision.name, cpu, bool(comp.external), getattr(comp, "max_registers", 0))
    ev = _evaluations.get(key)
    if ev is None:
        ev = _evaluations[key] = Evaluation(comp, precision, cpu)
    return ev


def make_derivative_kernel(ev: Evaluation):
    """The fused derivative (Deriv Eval in one kernel): [xdot, vdot]_i = [v_i, F'_i / m_i] in one
    pass over the particles, F' the force objects' forces after the colliders' contact forces, the
    same as the Witkin loop's clear / accumulate / gather (nailed particles: exactly 0). The time: ``t``;
    on the CPU ``clock[0]`` instead (the host writes it there and replays a graph of the launches)."""
    vec3, scalar = ev.vec3, ev.scalar
    particle_derivative = ev.derivative

    @ev.kernel()
    def derivative(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x, v,
        t: scalar,
        clock, ext,
        # out:
        acc,
        xdot_out: wp.array(dtype=vec3),
        vdot_out: wp.array(dtype=vec3),
    ):
        i = wp.tid()
        time = t
        if wp.static(ev.cpu):
            time = scalar(clock[0])
        xdot, vdot = particle_derivative(F, i, x, v, mass, inv_mass, free, time, ext, acc)
        xdot_out[i] = xdot
        vdot_out[i] = vdot

    return derivative


# clock[0] = t   (one thread: the fused derivative's time, recorded into a caller's CPU graph)
@wp.kernel
def set_time(clock: wp.array(dtype=wp.float64), t: wp.float64):
    clock[0] = t


def make_scatter_at_kernel(ev: Evaluation):
    """The CPU's scatter pass for the fused derivative, at the time clock[0]: acc += the k-th scatter
    term's element e."""
    S, vec3, scalar, scatter = ev.comp.struct, ev.vec3, ev.scalar, ev.comp.scatter

    @factory_kernel()
    def scatter_forces_at(F: S, k: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3),
                          clock: wp.array(dtype=wp.float64), acc: wp.array(dtype=vec3)):
        scatter(F, k, wp.tid(), x, v, scalar(clock[0]), acc)

    return scatter_forces_at
