"""Kernels of batches of worlds (particledyn/batch.py): one launch steps every world.

The state of a batch is stored as 2-D arrays, shape [world_count, particle_count] of vec3; a
thread (w, i) takes world w's rows ``x[w]``, ``v[w]`` (1-D views, no copy) and calls the same
generated force functions as a system run alone (particledyn.fused), with the world index ``w``
added so that a parameter that varies between worlds is read from its row ``F.param[w]``. So world
w of a batch computes exactly what the same scene computes alone, bit for bit.

What varies is chosen when the kernel is generated: a mass that does not vary is one row shared by
all worlds (``mass_row`` 0), a time step that does not vary is a scalar argument.
"""

from typing import Any

import warp as wp

from . import fused  # (the fused kernels' shared pieces)
from .modules import factory_kernel
from .solvers import symplectic
from .forces.gravity import gravity_potential
from .forces.springs import spring_potential
from .signatures import named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

NO_BLOWUP = fused.NO_BLOWUP
# A thread's world and particle indices are >= 0: masking with this is the identity on them, and it tells
# the compiler so (Warp's array access otherwise adds the wrap of a negative index to every access through
# them; kernels/forces/spring_walks.py masks its spring ends likewise).
INDEX_MASK = wp.constant(0x7FFFFFFF)
KERNEL_OPTIONS = fused.KERNEL_OPTIONS

#: The batched symplectic step's register cap on CUDA (0: none). Its world-row views of the state and
#: of a varied spring class table are 64-bit pointers held across the spring walk (a kernel
#: argument's pointer is not held in registers): 69 registers a thread, 3 blocks of 256 an SM;
#: capped at 64, 4 blocks (32 warps) for one spilled 4-byte value (ptxas, sm_90); the walk is
#: latency-bound, so the warps an SM holds set its speed (docs/performance.md).
SYMPLECTIC_MAX_REGISTERS = 64
#: Threads a block of the batched per-particle launches on CUDA.
CUDA_BLOCK_DIM = 256
#: The most threads a block of the symplectic step's shared-memory form (one block a world) on CUDA.
SHARED_BLOCK_DIM = 256
#: The shared-memory form's register cap on CUDA (0: none: ``launch_bounds`` of its block instead, so
#: ptxas fits the registers to the block). ptxas, sm_90, float32: 64 registers, no spill, where a
#: block of 256 holds its world (16 x 16) and at 1,024 threads (32 x 32); 64 with 8 bytes of spill
#: where a thread of 256 advances 4 particles (32 x 32: the loop keeps argument pointers live), 4
#: blocks an SM; capped at 64 that loop spills 20 bytes (benchmarks/batch_scale.py --variants).
SHARED_MAX_REGISTERS = 0
#: The most bytes of a world's state (x and v) that the symplectic step's shared-memory form holds
#: in a block's shared memory (chosen by default on CUDA): 48 KiB, a 32 x 32 cloth in float64, 2,048
#: particles in float32; four such blocks fit an SM's 228 KiB.
SHARED_STATE_BYTES = 48 * 1024
#: The fewest worlds an SM for the shared-memory form to be the default: it launches a block a world,
#: so fewer worlds leave SMs idle where the per-particle form's blocks (a world's particles over
#: several blocks) still fill them.
SHARED_MIN_WORLDS_PER_SM = 4


def shared_state_fits(particles: int, precision, cpu: bool) -> bool:
    """Whether a world's x and v (2 vec3 a particle) fit the shared-memory form on CUDA: at most
    :data:`SHARED_STATE_BYTES`."""
    return not cpu and 0 < 2 * int(particles) * 3 * wp.types.type_size_in_bytes(precision.scalar) <= SHARED_STATE_BYTES


def shared_state_default(particles: int, worlds: int, precision, device) -> bool:
    """Whether a batch's symplectic step takes the shared-memory form when not told: on CUDA, where a
    world's state fits (:func:`shared_state_fits`) and the worlds give every SM at least
    :data:`SHARED_MIN_WORLDS_PER_SM` blocks."""
    return shared_state_fits(particles, precision, device.is_cpu) and \
        int(worlds) >= SHARED_MIN_WORLDS_PER_SM * max(1, int(getattr(device, "sm_count", 0) or 0))


class BatchEvaluation:
    """The scene-specialized per-world functions the batched solver kernels call.

    Attributes:
        comp: The batched composition (``particle_force(F, w, i, x, v, xi, vi, m, t, f0)``, ...).
        vec3, scalar: The precision's types.
        cpu: Whether the scatter terms run first, in their own launch, into an accumulator.
        vary_mass, vary_dt: Whether mass and the time step are per world.
    """

    def __init__(self, comp, precision, cpu: bool, vary_mass: bool, vary_dt: bool):
        self.comp = comp
        self.vec3, self.scalar = precision.vec3, precision.scalar
        self.cpu = cpu
        self.vary_mass, self.vary_dt = vary_mass, vary_dt
        self.has_contact, self.has_respond, self.has_scatter = comp.has_contact, comp.has_respond, comp.has_scatter
        self.key = (comp.key, precision.name, cpu, vary_mass, vary_dt)
        S, vec3, scalar = comp.struct, self.vec3, self.scalar
        particle_force, contact_fn, respond_fn = comp.particle_force, comp.contact, comp.respond
        has_contact, has_respond = self.has_contact, self.has_respond
        has_scatter = cpu and self.has_scatter

        # The force on particle i of world w from the force objects (no contact forces), after what
        # the CPU's scatter pass put into acc[i] (reset to 0 for the next evaluation)
        @wp.func
        def applied(F: S, w: int, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), m: scalar, t: scalar,
                    acc: wp.array(dtype=vec3)):
            pre = vec3()
            if wp.static(has_scatter):
                pre = acc[i]
                acc[i] = vec3()
            return particle_force(F, w, i, x, v, x[i], v[i], m, t, pre)

        staged_force, applied_staged = comp.particle_force_staged, None
        if staged_force is not None:
            # applied, the particle terms' small tables read from T (comp.stage's views: shared memory)
            @wp.func
            def applied_staged(F: S, T: Any, w: int, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3),
                               m: scalar, t: scalar, acc: wp.array(dtype=vec3)):
                pre = vec3()
                if wp.static(has_scatter):
                    pre = acc[i]
                    acc[i] = vec3()
                return staged_force(F, T, w, i, x, v, x[i], v[i], m, t, pre)

        @wp.func
        def contact(F: S, w: int, i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar, t: scalar):
            if wp.static(has_contact):
                return contact_fn(F, w, i, xi, vi, f, inv_m, free, t)
            return f

        @wp.func
        def respond(F: S, w: int, i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar,
                    dt: scalar, t: scalar):
            if wp.static(has_respond):
                return respond_fn(F, w, i, x0, v0, a0, xi, vi, free, dt, t)
            return xi, vi

        discard = fused.discard_func(vec3, has_scatter)  # (a nailed particle's scatter sum dropped)

        # [xdot, vdot]_i of world w = [v_i, F'_i / m_i] at (x, v) and t (nailed: exactly 0), as the solo
        # fused derivative
        @wp.func
        def derivative(F: S, w: int, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), mass: scalar,
                       inv_mass: scalar, free: scalar, t: scalar, acc: wp.array(dtype=vec3)):
            if free == scalar(0.0):
                discard(i, acc)
                return vec3(), vec3()
            f0 = applied(F, w, i, x, v, mass, t, acc)
            return v[i], contact(F, w, i, x[i], v[i], f0, inv_mass, free, t) * inv_mass

        # world w's value of a quantity derived from the time step: its entry of `world` where dt
        # varies, else the one value
        @wp.func
        def step_value(one: Any, world: wp.array(dtype=Any), w: int):
            if wp.static(vary_dt):
                return world[w]
            return one

        # the row of world w's masses (0: one row shared by the worlds)
        @wp.func
        def mass_row(w: int):
            if wp.static(vary_mass):
                return w
            return 0

        # applied with the solo evaluation's external forces' argument (a batch has none: ext unused)
        @wp.func
        def world_applied(F: S, w: int, i: int, x: wp.array(dtype=vec3), v: wp.array(dtype=vec3), m: scalar,
                          t: scalar, ext: Any, acc: wp.array(dtype=vec3)):
            return applied(F, w, i, x, v, m, t, acc)

        self.applied, self.contact, self.respond, self.discard = applied, contact, respond, discard
        #: Whether the functions take a world index: True (``F, w, i, ...``).
        self.world = True
        #: World w's row and the watchdog's store of world w ([worlds, ...] arrays): ``row(a, w)`` = a[w] (a
        #: view), ``store_checked`` = fused.store_world_checked (the solo evaluation's forms).
        self.row, self.store_checked = fused.world_row, fused.store_world_checked
        #: The solo evaluation's world-indexed forms (kernels/fused.py): ``world_applied(F, w, i, x, v, m, t,
        #: ext, acc)`` (ext unused), ``world_contact`` = contact, ``world_respond`` = respond.
        self.world_applied, self.world_contact, self.world_respond = world_applied, contact, respond
        #: ``applied`` with the staged tables (None where the composition stages none).
        self.applied_staged = applied_staged
        self.derivative = derivative
        self.step_value, self.mass_row = step_value, mass_row
        #: The batched kernels' argument types by name (:func:`batch_arg_types`).
        self.arg_types = batch_arg_types(S, vec3, scalar)

    def kernel(self, *vocabularies: dict, **kernel_args):
        """``@factory_kernel(**kernel_args)`` for a batched kernel of this evaluation, its untyped
        arguments typed by name from :attr:`arg_types` (and ``vocabularies``: another family's names
        that the kernel shares, e.g. an embedded pair's stages')."""
        return fused.typed_kernel({k: t for v in vocabularies for k, t in v.items()} | self.arg_types, **kernel_args)


#: The names of the batched kernels' [worlds, particles] vec3 arrays: the state in and out, the scatter
#: pass's accumulator, the cached accelerations, the PCG's vectors, a Runge-Kutta stage's arrays.
BATCH_VECTORS = ("x_all", "v_all", "x_out", "v_out", "x_pred", "v_pred", "p_all", "acc_all", "a0", "a0_out", "a_cache",
                 "dv_out", "r_out", "z_out", "p_out") + fused.STAGE_VECTORS


def batch_arg_types(S, vec3, scalar) -> dict:
    """The vocabulary of the batched kernels (kernels/signatures.py's ``named``): each name one thing in
    every kernel that takes it. ``F``: the batch's struct; ``mass``, ``inv_mass``: [mass rows,
    particles]; ``free`` per particle; the vec3 arrays of BATCH_VECTORS; ``xb``, ``vb``, ``kb``: an
    embedded pair's banks; ``clock_*``: (time, step) per world in float64; ``flag``, ``flags``: per world;
    ``scal``: the PCG's scalars per world; ``active``, ``cond``, ``fresh``, ``par``, ``r0s``: per world;
    ``{q}_one`` / ``{q}_world``: a step quantity's one value or its values per world
    (``step_value``); ``limit``: the watchdog's bound; ``n``: the particle count, ``threads``: a world's."""
    per_world = wp.array(dtype=scalar)
    return {"F": S, **dict.fromkeys(("mass", "inv_mass"), wp.array2d(dtype=scalar)), "free": wp.array(dtype=scalar),
            **dict.fromkeys(BATCH_VECTORS, wp.array2d(dtype=vec3)),
            **dict.fromkeys(("xb", "vb", "kb"), wp.array3d(dtype=vec3)),
            **dict.fromkeys(("clock_in", "clock_out"), wp.array2d(dtype=wp.float64)),
            **dict.fromkeys(("flag", "flags"), wp.array2d(dtype=wp.int32)), "scal": wp.array2d(dtype=scalar),
            **dict.fromkeys(("active", "cond", "fresh", "par", "r0s"), wp.array(dtype=wp.int32)),
            **dict.fromkeys(("h_one", "hh_one", "kx_one", "kv_one", "limit"), scalar),
            **dict.fromkeys(("h_world", "hh_world", "kx_world", "kv_world"), per_world),
            "dt_one": wp.float64, "dt_world": wp.array(dtype=wp.float64), "n": int, "threads": int}


_evaluations: dict = {}


def evaluation(comp, precision, cpu: bool, vary_mass: bool, vary_dt: bool) -> BatchEvaluation:
    """The :class:`BatchEvaluation` of a batched composition, made once per generated code."""
    key = (comp.key, precision.name, cpu, vary_mass, vary_dt)
    ev = _evaluations.get(key)
    if ev is None:
        ev = _evaluations[key] = BatchEvaluation(comp, precision, cpu, vary_mass, vary_dt)
    return ev


#: ``factory(ev, *extra)``, made once per (factory, generated code, precision, what varies): the
#: solo stepper's cache (a BatchEvaluation's key names what varies).
cached_kernel = fused.cached_kernel


def make_scatter_kernel(ev: BatchEvaluation):
    """The CPU's scatter pass of every world: acc[w] += the k-th scatter term's elements 0 .. count - 1
    of world w in order, at the world's time plus t_offset (one thread a world, the threads in world
    order). With ``gated`` != 0 only the worlds with gate[w] != 0 (Verlet's fresh starts)."""
    S, vec3, scalar, scatter = ev.comp.struct, ev.vec3, ev.scalar, ev.comp.scatter

    # acc[w] += f of scatter elements 0 .. count - 1 of term k in world w, in order, at t_w + t_offset
    @factory_kernel()
    def batch_scatter_forces(F: S, k: int, count: int, x: wp.array2d(dtype=vec3), v: wp.array2d(dtype=vec3),
                             clock: wp.array2d(dtype=wp.float64), t_offset: wp.float64,
                             t_offset_world: wp.array(dtype=wp.float64), gated: int, gate: wp.array(dtype=wp.int32),
                             flag: wp.array2d(dtype=wp.int32), acc: wp.array2d(dtype=vec3)):
        w = wp.tid()
        if flag[w, 0] != NO_BLOWUP:
            return
        if gated != 0:
            if gate[w] == 0:
                return
        t = scalar(clock[w, 0] + ev.step_value(t_offset, t_offset_world, w))
        xw = x[w]
        vw = v[w]
        aw = acc[w]
        for e in range(count):
            scatter(F, w, k, e, xw, vw, t, aw)

    return batch_scatter_forces


# the address ``bytes`` bytes past ``base`` (a pointer's arithmetic, not an integer's: the compiler still
# sees where the pointer points, e.g. a shared-memory tile, and loads it as such)
@wp.func_native("return (uint64_t)((char*)base + bytes);")
def address_offset(base: wp.uint64, bytes: int) -> wp.uint64: ...


_shared_addresses: dict = {}


def shared_address(vec3, particles: int):
    """``address(t)``: the address of a shared tile of 1 x ``particles`` vec3 (a world's row,
    ``wp.tile_load(..., storage="shared")``: dense), for ``wp.array(ptr=address(t), shape=(particles,),
    dtype=vec3)``: the tile seen as a 1-D array, which the generated force functions index as they index
    a world's row (made once per type and size; ``vec3`` may be any type: a scalar tile of staged tables)."""
    key = (vec3, int(particles))
    got = _shared_addresses.get(key)
    if got is None:
        # address of the tile's first element (on CUDA in shared memory; on the CPU, Warp's tile arena)
        @wp.func_native("return (uint64_t)(t.data.ptr);")
        def address(t: wp.tile(dtype=vec3, shape=(1, int(particles)))) -> wp.uint64: ...

        got = _shared_addresses[key] = address
    return got


def shared_block_dim(particles: int, cpu: bool) -> int:
    """Threads a block (one block a world) of the shared-memory symplectic step: on CUDA a quarter of the world's
    particles rounded up to whole warps (four particles a thread: at one or two the block's tile copies are not
    hidden, at eight or more too few threads run; docs/performance.md), at most
    :data:`SHARED_BLOCK_DIM` (a thread then advances particles k, k + block, ..., k its index in the block); on
    the CPU 1 (Warp's CPU tiles: one thread a block)."""
    return 1 if cpu else max(32, min(SHARED_BLOCK_DIM, -(-int(particles) // 128) * 32))


def make_symplectic_euler_step(ev: BatchEvaluation, max_registers: int = 0, shared_particles: int = 0,
                               block_dim: int = 1):
    """Symplectic Euler for every world in one launch, thread (w, i): v1 = v0 + h f(x0, v0)/m;
    x1 = x0 + h v1; collisions; the world's watchdog (the same arithmetic as the solo fused step).
    Launched over (worlds, particles), on the CPU over (worlds, 1): a thread walks its world.
    ``max_registers`` > 0: the kernel's CUDA register cap (``cuda_max_registers``).

    ``shared_particles`` > 0 (the world's particle count): the shared-memory form, launched tiled
    (``wp.launch_tiled`` over the worlds, one block a world, of ``block_dim`` threads: the launch's;
    on the CPU 1): the block loads its world's x and v rows into shared tiles once (coalesced), then
    thread k of a block advances particles k, k + block_dim, ... (one particle where the block holds the
    world: no loop) with the same ``advance``, the rows being the tiles seen as 1-D arrays: every
    neighbour read of the spring walk is a shared-memory read, the arithmetic and its order unchanged
    (the same bits). Where the composition stages tables (``ev.comp.staged_size`` > 0: a spring set's
    ks, kd and rest per class, gravity's g, ...; particledyn.batch.compose_batch), the block first copies
    world w's into a shared tile too (``ev.comp.stage``) and the particle terms read them there
    (``ev.applied_staged``): a spring's three parameter loads from global memory, with their 64-bit
    index arithmetic, become three shared-memory loads at constant offsets."""
    S, vec3, scalar = ev.comp.struct, ev.vec3, ev.scalar


    # particle i of world w: v1 = v0 + h F'(x0, v0)/m; x1 = x0 + h v1; response; watchdog (the world's
    # rows x_in, v_in, acc as views; the rest indexed [w or mrow, i] where used: on a GPU a view held
    # across the spring walk is a 64-bit pointer in registers, where a kernel argument's is not)
    shared, P, B = shared_particles > 0, int(shared_particles), int(block_dim)
    staged = shared and ev.applied_staged is not None  # (the particle terms' small tables in shared memory)
    K = ev.comp.staged_size if staged else 0

    # (T: the staged tables' views where staged, else F, unused)
    @wp.func
    def advance(F: S, T: Any, w: int, i: int, mrow: int, mass: wp.array2d(dtype=scalar),
                inv_mass: wp.array2d(dtype=scalar), free: wp.array(dtype=scalar), x_in: wp.array(dtype=vec3),
                v_in: wp.array(dtype=vec3), t: scalar, clock_in: wp.array2d(dtype=wp.float64), h: scalar, limit: scalar,
                acc: wp.array(dtype=vec3), flag: wp.array2d(dtype=wp.int32), x_out: wp.array2d(dtype=vec3),
                v_out: wp.array2d(dtype=vec3)):
        xi = x_in[i]
        vi = v_in[i]
        if free[i] == scalar(0.0):  # nailed: exactly still
            ev.discard(i, acc)
            x_out[w, i] = xi
            v_out[w, i] = vi
            return 0
        if wp.static(staged):
            f0 = ev.applied_staged(F, T, w, i, x_in, v_in, mass[mrow, i], t, acc)
        else:
            f0 = ev.applied(F, w, i, x_in, v_in, mass[mrow, i], t, acc)
        im = inv_mass[mrow, i]
        f = ev.contact(F, w, i, xi, vi, f0, im, free[i], t)
        v1 = vi + h * (f * im)
        x1 = xi + h * v1
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, w, i, xi, vi, f0 * (im * free[i]), x1, v1, free[i], h, t)
        fused.store_world_checked(w, i, x1, v1, limit, clock_in, flag, x_out, v_out)
        return 0

    # world w: advance every particle (thread (w, i): particle i; on the CPU thread (w, 0) walks the
    # world's particles in order, one thread a world: no index division per particle). The shared
    # form: block w of B threads loads its world's x, v rows into shared tiles; thread k of the block
    # advances particles k, k + B, ... reading the tiles (as 1-D arrays); where the composition stages tables
    # (a spring set's per-class ks, kd, rest; gravity), the block first copies world w's into shared memory,
    # which the spring walk then reads instead of global memory
    cap = {"cuda_max_registers": int(max_registers)} if max_registers > 0 and not ev.cpu else {}
    address, aligned, table_address = None, False, None
    if shared:
        address = shared_address(vec3, P)
        table_address = shared_address(scalar, max(K, 1))
        # rows of whole 16-byte units (a Warp allocation is 256-byte aligned): the vectorized tile copy alone
        aligned = P * wp.types.type_size_in_bytes(vec3) % 16 == 0
        if not cap and not ev.cpu:  # (registers for B threads: 64 at most for blocks of 1,024)
            cap = {"launch_bounds": B}

    @ev.kernel(**cap)
    def batch_symplectic_euler_step(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_all, v_all, clock_in, h_one, dt_one, h_world, dt_world, limit,
        # out:
        acc_all, flag, x_out, v_out, clock_out,
    ):
        w, j = wp.tid()  # (the shared form: block w, thread j of the block)
        if wp.static(shared):  # (>= 0, masked as such: no negative index wraps where the particles are indexed)
            w = w & INDEX_MASK
            j = j & INDEX_MASK
        if wp.static(staged):
            # (copied before the state's tile loads, whose barriers publish them to the block)
            tables = wp.tile_empty(shape=(1, K), dtype=scalar, storage="shared")
            T = ev.comp.stage(F, w, table_address(tables), j, B)
        else:
            T = F
        if wp.static(shared):
            # (every thread of the block takes part in the loads, before any returns; row w of the dense 2-D
            # arrays, copied 16 bytes at a time where rows are whole 16-byte units)
            x_tile = wp.tile_load(x_all, shape=(1, P), offset=(w, 0), storage="shared", bounds_check=False,
                                  aligned=wp.static(aligned))
            v_tile = wp.tile_load(v_all, shape=(1, P), offset=(w, 0), storage="shared", bounds_check=False,
                                  aligned=wp.static(aligned))
        if flag[w, 0] != NO_BLOWUP:
            return
        h = ev.step_value(h_one, h_world, w)
        if j == 0:
            fused.advance_clock(clock_in[w], ev.step_value(dt_one, dt_world, w), clock_out[w])
        t = scalar(clock_in[w, 0])
        mrow = ev.mass_row(w)
        if wp.static(shared):
            x_in = wp.array(ptr=address(x_tile), shape=(P,), dtype=vec3)
            v_in = wp.array(ptr=address(v_tile), shape=(P,), dtype=vec3)
        else:
            x_in = x_all[w]
            v_in = v_all[w]
        acc = acc_all[w]
        if wp.static(shared and B >= P):  # a thread a particle
            if j < P:
                advance(F, T, w, j, mrow, mass, inv_mass, free, x_in, v_in, t, clock_in, h, limit, acc, flag, x_out,
                        v_out)
        elif wp.static(shared):
            for i in range(j, P, B):
                advance(F, T, w, i, mrow, mass, inv_mass, free, x_in, v_in, t, clock_in, h, limit, acc, flag, x_out,
                        v_out)
        elif wp.static(ev.cpu):
            for i in range(free.shape[0]):
                advance(F, T, w, i, mrow, mass, inv_mass, free, x_in, v_in, t, clock_in, h, limit, acc, flag, x_out,
                        v_out)
        else:
            advance(F, T, w, j, mrow, mass, inv_mass, free, x_in, v_in, t, clock_in, h, limit, acc, flag, x_out, v_out)

    return batch_symplectic_euler_step


def make_verlet_steps(ev: BatchEvaluation):
    """Velocity Verlet for every world in two launches (kick-drift, then evaluate-kick): thread (w, i)
    runs the solo fused step's per-particle functions (kernels/solvers/symplectic.py's
    ``verlet_particle_funcs``) on world w's rows; a0 is the last step's end acceleration, or evaluated
    afresh (fresh[w]: the world's first step after a reset; every step with colliders).

    Returns:
        (begin, end) kernels.
    """
    begin_at, end_at = symplectic.verlet_particle_funcs(ev)

    # particle i of world w (h its step): v_half = v0 + h/2 a0; x1 = x0 + h v_half; v_pred = v_half + h/2 a0
    @ev.kernel()
    def batch_verlet_begin(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_all, v_all, clock_in, fresh, h_one, hh_one, h_world, hh_world,
        # out:
        acc_all, a_cache, a0_out, flag, x_pred, v_pred, v_out,
    ):
        w, i = wp.tid()
        if flag[w, 0] != NO_BLOWUP:
            return
        mrow = ev.mass_row(w)
        begin_at(F, w, mrow, i, mass, inv_mass, free, x_all[w], v_all[w], clock_in, 0, fresh[w],
                 ev.step_value(h_one, h_world, w), ev.step_value(hh_one, hh_world, w), acc_all[w], a_cache, a0_out,
                 x_pred, v_pred, v_out)

    # particle i of world w: a1 = f(x1, v_pred)/m; v1 = v_half + h/2 a1; collisions; the world's watchdog
    @ev.kernel()
    def batch_verlet_end(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x_all, v_all, clock_in,
        x_pred_all: wp.array2d(dtype=ev.vec3),
        v_pred_all: wp.array2d(dtype=ev.vec3),
        a0, h_one, hh_one, dt_one, h_world, hh_world, dt_world, limit,
        # out:
        acc_all, a_cache, fresh, flag, x_out, v_out, clock_out,
    ):
        w, i = wp.tid()
        dt = ev.step_value(dt_one, dt_world, w)
        if not fused.step_goes_on(i, flag[w], clock_in[w], dt, clock_out[w]):
            return
        if i == 0:
            fresh[w] = 0
        mrow = ev.mass_row(w)
        end_at(F, w, mrow, i, mass, inv_mass, free, x_all, v_all, clock_in, 0, x_pred_all[w], v_pred_all[w], a0,
               ev.step_value(h_one, h_world, w), ev.step_value(hh_one, hh_world, w), dt, limit, acc_all[w], a_cache,
               flag, x_out, v_out)

    return batch_verlet_begin, batch_verlet_end


def make_rk_stage(ev: BatchEvaluation):
    """One stage of an explicit Runge-Kutta method whose stage j + 1 uses only stage j (Euler,
    midpoint, RK4) for every world, evaluation and update fused, as the solo fused stage: k_j =
    f(Y_j) at t + c_j h, then Y_{j+1} = y + (a_{j+1,j} h) k_j, or (last stage) y1 = y + hb sum_l
    w_l k_l (added in stage order) with the colliders' response and the world's watchdog."""
    scalar = ev.scalar

    # world w: k_j = f(Y_j, t + c_j h); Y_{j+1} = y + a h k_j, or y1 = y + hb sum_l w_l k_l
    @ev.kernel()
    def batch_rk_stage(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        y_x, y_v, arg_x, arg_v, clock_in,
        # The stage: weight, first / last; per world (or one): time offset, next-stage coefficient,
        # the final factor hb, h, dt
        wt: scalar,
        first: int,
        last: int,
        t_offset_one: wp.float64,
        coef_one: scalar,
        hb_one: scalar,
        h_one, dt_one,
        t_offset_world: wp.array(dtype=wp.float64),
        coef_world: wp.array(dtype=scalar),
        hb_world: wp.array(dtype=scalar),
        h_world, dt_world, limit,
        # out:
        acc_all, sum_x, sum_v, a0, flag, out_x, out_v, clock_out,
    ):
        w, i = wp.tid()
        if flag[w, 0] != NO_BLOWUP:
            return
        t_offset = ev.step_value(t_offset_one, t_offset_world, w)
        coef = ev.step_value(coef_one, coef_world, w)
        hb = ev.step_value(hb_one, hb_world, w)
        h = ev.step_value(h_one, h_world, w)
        dt = ev.step_value(dt_one, dt_world, w)
        mrow = ev.mass_row(w)
        is_first = first != 0
        is_last = last != 0
        acc = acc_all[w]
        if is_last and i == 0:
            fused.advance_clock(clock_in[w], dt, clock_out[w])
        if free[i] == scalar(0.0):  # nailed: k = 0, every stage argument is y
            ev.discard(i, acc)
            out_x[w, i] = y_x[w, i]
            out_v[w, i] = y_v[w, i]
            return
        xi = arg_x[w, i]
        vi = arg_v[w, i]
        im = inv_mass[mrow, i]
        f0 = ev.applied(F, w, i, arg_x[w], arg_v[w], mass[mrow, i], scalar(clock_in[w, 0] + t_offset), acc)
        kv = ev.contact(F, w, i, xi, vi, f0, im, free[i], scalar(clock_in[w, 0] + t_offset)) * im
        kx = vi
        if wp.static(ev.has_respond):
            if is_first:
                a0[w, i] = f0 * (im * free[i])
        sx = wt * kx
        sv = wt * kv
        if not is_first:
            sx = sum_x[w, i] + sx
            sv = sum_v[w, i] + sv
        if not is_last:
            sum_x[w, i] = sx
            sum_v[w, i] = sv
            out_x[w, i] = y_x[w, i] + coef * kx
            out_v[w, i] = y_v[w, i] + coef * kv
            return
        x1 = y_x[w, i] + hb * sx
        v1 = y_v[w, i] + hb * sv
        if wp.static(ev.has_respond):
            x1, v1 = ev.respond(F, w, i, y_x[w, i], y_v[w, i], a0[w, i], x1, v1, free[i], h, scalar(clock_in[w, 0]))
        fused.store_world_checked(w, i, x1, v1, limit, clock_in, flag, out_x, out_v)

    return batch_rk_stage


def make_embedded_kernels(ev: BatchEvaluation, method):
    """An embedded Runge-Kutta pair (Dormand-Prince 5(4), 8(5,3): ``method``, a
    kernels/solvers/embedded.py Method) for every world with its own step size, as the solo fused
    stages (their :func:`~kernels.solvers.embedded.stage_tail`): the state and stage arguments are
    banks [4, worlds, particles] of x and v (slots par[w] and 1 - par[w]: the state and the
    solution; 2, 3: the stage arguments), the stages [worlds, last + 1, 2 particles] (world w's
    rows: a 2-D view, as the solo stage array) with the FSAL rows 0 and ``last`` swapping per world
    (r0[w]); each world's stage times [worlds, last + 1] and step h[w] come from the host. Worlds
    with active[w] = 0 are left untouched.

    Returns:
        (start, first, stage, ev.derivative, scatter) kernels.
    """
    from .solvers.embedded import stage_arg_types, stage_row_func, stage_tail, stage_types

    S, vec3, scalar = ev.comp.struct, ev.vec3, ev.scalar
    scatter = ev.comp.scatter
    stage_row = stage_row_func(method.last)
    tail = stage_tail(vec3, scalar, method)
    w_vec = stage_types(scalar, method)[1]
    first_row = method.first_row

    # [xdot, vdot] of world w at (x[w], v[w]) and t[w] into out[w] (x part, then v part)
    @ev.kernel()
    def batch_embedded_derivative(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        t: wp.array(dtype=wp.float64),
        active,
        # out:
        acc_all,
        out: wp.array2d(dtype=vec3),
    ):
        w, i = wp.tid()
        if active[w] == 0:
            return
        mrow = ev.mass_row(w)
        n = free.shape[0]
        dx, dv = ev.derivative(F, w, i, x[w], v[w], mass[mrow, i], inv_mass[mrow, i], free[i], scalar(t[w]), acc_all[w])
        out[w, i] = dx
        out[w, n + i] = dv

    # k_0 of world w = f(y, t_w) into its FSAL row r0[w]   (at the start of a run)
    @ev.kernel()
    def batch_embedded_start(
        # Model:
        F, mass, inv_mass, free,
        # State in:
        xb, vb, par, r0s,
        t0: wp.array(dtype=wp.float64),
        active,
        # out:
        acc_all, kb,
    ):
        w, i = wp.tid()
        if active[w] == 0:
            return
        mrow = ev.mass_row(w)
        n = free.shape[0]
        dx, dv = ev.derivative(F, w, i, xb[par[w], w], vb[par[w], w], mass[mrow, i], inv_mass[mrow, i], free[i],
                            scalar(t0[w]), acc_all[w])
        kb[w, r0s[w], i] = dx
        kb[w, r0s[w], n + i] = dv

    # stage 1's argument y + h (a_r0 k_0) into bank slot 2   (the solo first_argument)
    @ev.kernel()
    def batch_embedded_first(
        a: wp.array2d(dtype=scalar),
        r0s, par,
        h: wp.array(dtype=scalar),
        active, kb,
        # out:
        xb, vb,
    ):
        w, i = wp.tid()
        if active[w] == 0:
            return
        n = xb.shape[2]
        r0 = r0s[w]
        p = par[w]
        xb[2, w, i] = xb[p, w, i] + h[w] * (a[first_row, 0] * kb[w, r0, i])
        vb[2, w, i] = vb[p, w, i] + h[w] * (a[first_row, 0] * kb[w, r0, n + i])

    # stage s of world w: k_s = f(Y_s, t + c_s h); then stage_tail's next argument (into out_slot; -2:
    # the solution's slot 1 - par[w]) and error terms
    @ev.kernel(stage_arg_types(scalar, method))
    def batch_embedded_stage(
        # Model:
        F, mass, inv_mass, free, a, e,
        # The stage:
        s,
        arg_slot: int,
        out_slot: int,
        # State in:
        par, r0s,
        times: wp.array2d(dtype=wp.float64),
        h: wp.array(dtype=scalar),
        active, atol, rtol,
        # out:
        acc_all, xb, vb, kb,
        w_out: wp.array2d(dtype=w_vec),
    ):
        w, i = wp.tid()
        if active[w] == 0:
            return
        mrow = ev.mass_row(w)
        p = par[w]
        r0 = r0s[w]
        n = free.shape[0]
        arg = arg_slot
        if arg < 0:  # -2: the solution's slot
            arg = 1 - p
        k = kb[w]
        dx, dv = ev.derivative(F, w, i, xb[arg, w], vb[arg, w], mass[mrow, i], inv_mass[mrow, i], free[i],
                            scalar(times[w, s]), acc_all[w])
        k[stage_row(s, r0), i] = dx
        k[stage_row(s, r0), n + i] = dv
        x1, v1, wx, wv, next_arg, error = tail(a, e, k, s, r0, i, n, xb[p, w, i], vb[p, w, i], xb[arg, w, i],
                                               vb[arg, w, i], h[w], atol, rtol)
        out = out_slot
        if out < 0:  # -2: the solution's slot
            out = 1 - p
        if next_arg != 0:
            xb[out, w, i] = x1
            vb[out, w, i] = v1
        if error != 0:
            w_out[w, i] = wx
            w_out[w, n + i] = wv

    # acc[w] += f of scatter elements 0 .. count - 1 of term k in world w, in order, at the stage's time
    # (bank slot of the argument; one thread a world: the CPU's pass)
    @factory_kernel()
    def batch_embedded_scatter(F: S, k: int, count: int, m: int, arg_slot: int, xb: wp.array3d(dtype=vec3),
                               vb: wp.array3d(dtype=vec3), par: wp.array(dtype=wp.int32),
                               times: wp.array2d(dtype=wp.float64), active: wp.array(dtype=wp.int32),
                               acc: wp.array2d(dtype=vec3)):
        w = wp.tid()
        if active[w] == 0:
            return
        arg = arg_slot  # -1: the state's slot, -2: the solution's
        if arg == -1:
            arg = par[w]
        if arg == -2:
            arg = 1 - par[w]
        xw = xb[arg, w]
        vw = vb[arg, w]
        aw = acc[w]
        for e in range(count):
            scatter(F, w, k, e, xw, vw, scalar(times[w, m]), aw)

    return (batch_embedded_start, batch_embedded_first, batch_embedded_stage, batch_embedded_derivative,
            batch_embedded_scatter)


# --- per-world life: reset, restore -------------------------------------------------------------

#: The per-world kernels' vocabulary (kernels/signatures.py's ``named``; generic over precision): each name
#: one thing in every kernel that takes it. Rows [worlds, particles] of the positions and velocities (``x``,
#: ``v``; the initial ``x0``, ``v0``; another buffer's ``x_src``, ``v_src``; the written ``x_out``, ``v_out``),
#: the worlds' clocks (time, step) ``clock_src``, ``clock_out`` and watchdog flags ``flag_out``; the model's
#: ``mass`` [mass rows, particles] and ``free`` per particle.
WORLD_ROWS = {**dict.fromkeys(("x", "v", "x0", "v0", "x_src", "v_src", "x_out", "v_out", "mass"),
                             wp.array2d(dtype=Any)),
              **dict.fromkeys(("clock_src", "clock_out"), wp.array2d(dtype=wp.float64)),
              "flag_out": wp.array2d(dtype=wp.int32), "free": wp.array(dtype=Any)}


# world w (mask[w] != 0) back to its initial state: x = x0[w or 0], v = v0[w or 0], clock = 0,
# the watchdog's flag cleared, the CPU scatter accumulator zeroed
@wp.kernel
@named(WORLD_ROWS)
def reset_worlds(
    mask: wp.array(dtype=wp.int32),
    x0, v0,
    x0_per_world: int,
    v0_per_world: int,
    # out:
    x_out, v_out, clock_out, flag_out,
):
    w, i = wp.tid()
    if mask[w] == 0:
        return
    x_out[w, i] = x0[w * x0_per_world, i]
    v_out[w, i] = v0[w * v0_per_world, i]
    if i == 0:
        clock_out[w, 0] = wp.float64(0.0)
        clock_out[w, 1] = wp.float64(0.0)
        flag_out[w, 0] = NO_BLOWUP
        flag_out[w, 1] = NO_BLOWUP


# world w's state and clock from the other buffer where take[w] != 0 (a frozen world's last good state)
@wp.kernel
@named(WORLD_ROWS)
def take_rows(
    take: wp.array(dtype=wp.int32),
    x_src, v_src, clock_src,
    # out:
    x_out, v_out, clock_out,
):
    w, i = wp.tid()
    if take[w] == 0:
        return
    x_out[w, i] = x_src[w, i]
    v_out[w, i] = v_src[w, i]
    if i == 0:
        clock_out[w, 0] = clock_src[w, 0]
        clock_out[w, 1] = clock_src[w, 1]


# --- per-world diagnostics: one thread per world sums its particles and springs in order ----------


# world w: [kinetic sum 1/2 m |v|^2, gravity sum of gravity_potential, springs sum of spring_potential,
# max |l - r|/r, max |v|] (free particles; float64 sums in index order: deterministic)
@wp.kernel
@named(WORLD_ROWS)
def world_diagnostics(
    # Model:
    mass, free,
    g: wp.array2d(dtype=Any),
    has_gravity: int,
    ends: wp.array(dtype=wp.vec2i),
    cls: wp.array(dtype=wp.int32),
    ks: wp.array2d(dtype=Any),
    rest: wp.array(dtype=Any),
    # State in:
    x, v,
    # out:
    out: wp.array2d(dtype=wp.float64),
):
    w = wp.tid()
    mrow = wp.min(w, mass.shape[0] - 1)
    grow = wp.min(w, g.shape[0] - 1)
    krow = wp.min(w, ks.shape[0] - 1)
    kinetic = wp.float64(0.0)
    gravity = wp.float64(0.0)
    speed = wp.float64(0.0)
    for i in range(x.shape[1]):
        vi = v[w, i]
        mf = mass[mrow, i] * free[i]
        kinetic += wp.float64(type(mf)(0.5) * mf * wp.dot(vi, vi))
        if has_gravity != 0:
            gravity += wp.float64(gravity_potential(mf, g[grow, 0], x[w, i]))
        speed = wp.max(speed, wp.float64(wp.length(vi)))
    springs = wp.float64(0.0)
    strain = wp.float64(0.0)
    for s in range(ends.shape[0]):
        c = cls[s]
        r = rest[c]
        length = wp.length(x[w, ends[s][0]] - x[w, ends[s][1]])
        stretch = length - r
        springs += wp.float64(spring_potential(stretch, ks[krow, c]))
        if r > type(r)(0.0):
            strain = wp.max(strain, wp.float64(wp.abs(stretch / r)))
    out[w, 0] = kinetic
    out[w, 1] = gravity
    out[w, 2] = springs
    out[w, 3] = strain
    out[w, 4] = speed
