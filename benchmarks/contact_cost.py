"""What each shape collider adds to a step: a size x size cloth, half of it lying on the shape.

The cloth (1 m x 1 m, structural, shear and flip bend springs, built with ``Builder.add_cloth_mesh``
from a quad grid) has its x < 0 half laid onto the collider's top surface and its other half flat
beside it, falling freely: about half the particles are in contact. Colliders: none (the bare
step), a plane, a sphere, a box, a capsule, a moving box (velocity and angular velocity), a user SDF
sphere, a triangle-mesh sphere (an icosphere of 20,480 triangles), and self-contact (thickness half the
spacing; on the flat cloth, no collider); a shape's name with "-<N>r" (mesh-64r, sphere-40r) is the same
shape with its fused kernel capped at N registers a thread on CUDA (more threads resident; spills), "-0r"
with none (a closed mesh's step is capped at 80 by default: "mesh-0r" is it uncapped). Each is
stepped with symplectic Euler on particledyn's fast path (``system.run``: the fused kernel; on CUDA the
stepper's captured graphs), after a warm-up that compiles, allocates and lets the cloth settle; the median of
--repeats. Compile time is left out. ``in_contact`` is the fraction of particles at x < 0, ``on_shape`` the
fraction within 1 mm of the sphere's or box's surface after the warm-up.

A cloth laid onto a curved shape (sphere, SDF, mesh: the sphere's drape; capsule: the capsule's) has its rest
lengths and masses from the drape, so its springs have as many parameter classes as distinct lengths (1.7 M at
1024 x 1024): more than the GPU's ELL walk packs (127), so its springs run the ELL walk with a rest length per
slot (``ell-rest``), a different (costlier) step from the flat cloth's. A "-grid" row ("sphere-grid") is the
bare step's own grid cloth (its rest lengths and masses: the same springs and walk) with its x < 0 half laid
onto the shape (stretched over it: it settles on it during the timing's few milliseconds). Each row names its
cloth's walk (``springs``) and is timed against the bare step of its own cloth (the same cloth, no collider:
``cloth_bare_ms``; for the grid cloth the "none" row): ``vs_bare``, the step with the collider over the same
cloth's step without it, is what the collider adds, and what the targets (a sphere and a box <= 1.10x, the mesh
<= 2x) are judged on: for the sphere its "sphere-grid" row (the bare step's own cloth), with the draped row's
beside it. ``vs_flat`` is the ratio to the grid cloth's bare step (the "none" row) whatever the cloth.
On CUDA each row gives the fused step's registers a thread, its local memory [B] and the blocks of 256 threads
an SM holds (``regs``, ``local_B``, ``blocks_sm``; the bare step's too). ``--ptx DIR`` needs no GPU: it
compiles each collider's fused step for sm_90 (NVRTC) into DIR and prints ptxas's registers, stack and spills
(where ``ptxas`` is on PATH) and the PTX's instruction counts.

    python benchmarks/contact_cost.py --device cuda:0 --sizes 256,1024 --newton
    python benchmarks/contact_cost.py --device cuda:0 --sizes 1024 --newton --colliders none,sphere-grid,sphere,box,mesh
    python benchmarks/contact_cost.py --device cpu --sizes 64,128 --steps 20
    python benchmarks/contact_cost.py --ptx /tmp/contact-ptx --colliders none,plane,sphere,box,capsule,mesh

Newton (``--newton``, not a dependency) runs the same cloth (the state particledyn's warm-up left, its
springs and masses) with the same static plane, sphere, box, capsule or mesh through its particle-shape
contact: a ``CollisionPipeline``'s ``collide`` (contact generation into its contact buffers) and
``SolverSemiImplicit`` each step, two steps a captured CUDA graph on a GPU (eager where capture fails, and
said so). ``newton_vs_pd`` is Newton's step over particledyn's. Colliders run in the targets' order (bare,
sphere, box, mesh, self-contact first), each at every size in turn, each row with ``at_s``, the seconds
since the start; the table lists them by size.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import statistics
import time
import typing

import numpy as np
import warp as wp

import particledyn as pd
from particledyn.bench import device_name

R = 1.0  # sphere and mesh radius [m]


@wp.func
def sdf_sphere(x: typing.Any, t: typing.Any):
    # a sphere of radius 1 about (-0.25, -1, 0)
    c = type(x)(type(t)(-0.25), type(t)(-1.0), type(t)(0.0))
    r = x - c
    length = wp.length(r)
    return length - type(t)(1.0), r / length


def icosphere(subdivisions: int):
    """Unit icosphere: (vertices [V, 3], outward triangles [20 * 4^s, 3])."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = v[unique[:, 0]] + v[unique[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inverse.reshape(3, -1).T + len(v)  # midpoints of edges (0 1), (1 2), (2 0) of each face
        v = np.vstack([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        f = np.concatenate([np.stack([a, m[:, 0], m[:, 2]], 1), np.stack([b, m[:, 1], m[:, 0]], 1),
                            np.stack([c, m[:, 2], m[:, 1]], 1), m])
    return v, f


def top(kind: str, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Height of each collider's top surface under (x, z), for x in [-0.5, 0]."""
    if kind in ("sphere", "sdf", "mesh"):
        return np.sqrt(np.maximum(R * R - (x + 0.25) ** 2 - z ** 2, 0.0)) - R
    if kind == "capsule":
        return np.sqrt(np.maximum(0.25 - (x + 0.25) ** 2, 0.0)) - 0.5
    return np.zeros_like(x)


def add_collider(b, kind: str, mesh, size: int):
    if kind == "plane":
        b.add_plane((0, 0, 0), (0, 1, 0), restitution=0.0, friction=0.3)
    elif kind == "sphere":
        b.add_sphere((-0.25, -R, 0.0), R, restitution=0.0, friction=0.3)
    elif kind == "box":
        b.add_box((-0.25, -0.5, 0.0), (0.25, 0.5, 0.6), restitution=0.0, friction=0.3)
    elif kind == "moving-box":
        b.add_box((-0.25, -0.5, 0.0), (0.25, 0.5, 0.6), restitution=0.0, friction=0.3, velocity=(0.01, 0, 0),
                  angular_velocity=(0, 1e-3, 0))
    elif kind == "capsule":
        b.add_capsule((-0.25, -0.5, -0.6), (-0.25, -0.5, 0.6), 0.5, restitution=0.0, friction=0.3)
    elif kind == "sdf":
        b.add_sdf_collider(sdf_sphere, restitution=0.0, friction=0.3)
    elif kind == "mesh":
        v, f = mesh
        b.add_mesh_collider(v * R + np.array([-0.25, -R, 0.0]), f, restitution=0.0, friction=0.3)
    elif kind == "self-contact":  # (on the flat cloth: every particle queries its neighbours)
        b.self_contact(0.5 / (size - 1), stiffness=200.0)


def capped(kind: str) -> tuple[str, int]:
    """("mesh", 64) for "mesh-64r" (the collider, its fused kernel's register cap), (kind, 0) else."""
    got = re.fullmatch(r"(.+)-(\d+)r", kind)
    return (got.group(1), int(got.group(2))) if got else (kind, 0)


def shape_of(kind: str) -> str:
    """The collider of a row: "sphere" for "sphere-grid" (the sphere under the grid cloth), "mesh" for "mesh-64r"."""
    base = capped(kind)[0]
    return base[:-len("-grid")] if base.endswith("-grid") else base


def cloth_of(kind: str) -> str:
    """The cloth a collider lies under: "flat" (the bare step's grid cloth: its rest lengths and masses, also for
    a "-grid" row, whose x < 0 half is laid onto the shape), or the shape it is draped over ("sphere", "capsule":
    rest lengths and masses from the drape)."""
    base = capped(kind)[0]
    if base.endswith("-grid"):
        return "flat"
    if base in ("sphere", "sdf", "mesh"):
        return "sphere"
    return "capsule" if base == "capsule" else "flat"


#: Rest-length classes a quantized draped cloth keeps (the ELL walk packs 127 parameter classes).
QUANTIZED_CLASSES = 120


def quantize_rest_lengths(b: pd.Builder, classes: int = QUANTIZED_CLASSES) -> float:
    """Rounds the builder's spring rest lengths to at most ``classes`` parameter classes (levels evenly spaced
    within each (stiffness, damping) group), so the springs run the GPU's ELL walk; returns the largest change
    relative to a spring's length (the prestress it leaves)."""
    ks, kd, rest = (np.concatenate(getattr(b, name)) for name in ("_spring_ks", "_spring_kd", "_spring_rest"))
    groups, group = np.unique(np.stack([ks, kd], 1), axis=0, return_inverse=True)
    levels = max(classes // len(groups), 1)
    out = rest.copy()
    for g in range(len(groups)):
        r = rest[group == g]
        lo, hi = r.min(), r.max()
        if hi > lo:
            step = (hi - lo) / levels
            out[group == g] = lo + (np.minimum(np.floor((r - lo) / step), levels - 1) + 0.5) * step
    sizes = [len(r) for r in b._spring_rest]
    b._spring_rest = list(np.split(out, np.cumsum(sizes)[:-1]))
    return float(np.max(np.abs(out - rest) / rest))


def cloth_on(kind: str, size: int, mesh, collider: bool = True, quantize: bool = False) -> pd.Builder:
    """The size x size cloth of collider ``kind`` (its x < 0 half on the shape), with the collider, or (collider
    False) the same cloth without it (its own bare step); ``quantize``: a draped cloth's rest lengths rounded
    to :data:`QUANTIZED_CLASSES` classes (the ELL walk, as the flat cloth's)."""
    base = shape_of(kind)
    h = 1.0 / (size - 1)
    cols, rows = np.meshgrid(np.arange(size), np.arange(size))
    idx = rows * size + cols
    x, z = cols.reshape(-1) * h - 0.5, rows.reshape(-1) * h - 0.5
    # x < 0: on the surface; x >= 0: the surface's height at x = 0, continued flat (off the shape)
    y = top(base, np.minimum(x, 0.0), z) if base not in ("none", "self-contact") else np.zeros_like(x)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    b = pd.Builder()
    grid = cloth_of(kind) == "flat"  # (the flat grid's rest lengths and masses, laid onto the shape)
    b.add_cloth_mesh(np.stack([x, np.zeros_like(y) if grid else y, z], 1), quads, density=0.2, stiffness=200.0,
                     damping=0.02, bend_stiffness=20.0)
    if grid:
        b._pos[-1] = np.stack([x, y, z], 1)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    if quantize and not grid:
        quantize_rest_lengths(b)
    cap = capped(kind)[1]
    if not collider:
        return b
    add_collider(b, base, mesh, size)
    if capped(kind)[0] != kind:  # its responding fused kernels capped at `cap` registers a thread (CUDA; 0: none)
        b._colliders[-1]._max_registers = cap
    return b


NEWTON_KINDS = ("none", "plane", "sphere", "box", "capsule", "mesh")


def newton_stepper(system, kind: str, mesh, device):
    """Newton 1.8 on the same cloth (``system``'s state, springs and masses) with the same static shape: its
    particle-shape contact (a ``CollisionPipeline``'s ``collide`` each step, into its contact buffers, then
    ``SolverSemiImplicit``), two steps a CUDA graph on a GPU (as particledyn's), eager on the CPU. Returns
    run(k, dt) or None for a collider Newton has no such shape for (a moving box, a user SDF, self-contact)."""
    if kind not in NEWTON_KINDS:
        return None
    import newton

    from particledyn.bench import newton_peer

    def shapes(b):
        if kind == "plane":
            b.add_ground_plane()
        elif kind == "sphere":
            b.add_shape_sphere(-1, xform=wp.transform(wp.vec3(-0.25, -R, 0.0), wp.quat_identity()), radius=R)
        elif kind == "box":
            b.add_shape_box(-1, xform=wp.transform(wp.vec3(-0.25, -0.5, 0.0), wp.quat_identity()), hx=0.25, hy=0.5,
                            hz=0.6)
        elif kind == "capsule":  # (Newton's capsule lies along its local z, as ours does)
            b.add_shape_capsule(-1, xform=wp.transform(wp.vec3(-0.25, -0.5, 0.0), wp.quat_identity()), radius=0.5,
                                half_height=0.6)
        elif kind == "mesh":
            v, f = mesh
            b.add_shape_mesh(-1, xform=wp.transform(wp.vec3(-0.25, -R, 0.0), wp.quat_identity()),
                             mesh=newton.Mesh(v * R, f.reshape(-1)))

    model, solver = newton_peer(system, device, shapes)
    state = {"a": model.state(), "b": model.state()}
    pipeline = newton.CollisionPipeline(model) if kind != "none" else None
    contacts = pipeline.contacts() if pipeline is not None else None

    def step(dt):
        state["a"].clear_forces()
        if pipeline is not None:
            pipeline.collide(state["a"], contacts)
        solver.step(state["a"], state["b"], None, contacts, dt)
        state["a"], state["b"] = state["b"], state["a"]

    dev = wp.get_device(device)
    graph = {}

    def run(k, dt):
        if not dev.is_cuda:
            for _ in range(k):
                step(dt)
            return
        if dt not in graph:  # two steps (the states swap back), captured after two outside the capture
            step(dt)
            step(dt)
            try:
                with wp.ScopedCapture(device=dev) as cap:
                    step(dt)
                    step(dt)
                graph[dt] = cap.graph
            except Exception as exc:  # (a pipeline that cannot be captured: eager, and said so)
                print(f"newton {kind}: no graph ({type(exc).__name__}: {exc}); eager", flush=True)
                graph[dt] = None
        if graph[dt] is None:
            for _ in range(k):
                step(dt)
            return
        for _ in range(max(1, k // 2)):
            wp.capture_launch(graph[dt])

    return run


def timed(run, steps: int, repeats: int, device) -> float:
    out = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        run(steps)
        wp.synchronize_device(device)
        out.append((time.perf_counter() - t0) / steps)
    return statistics.median(out)


def spring_walk(system, cpu: bool) -> str:
    """The springs' walk in the fused step on the CPU or a GPU (``Springs.walk``): "ell", "ell-rest" (more
    parameter classes than a packed slot holds: the rest lengths per slot), "csr" (too many (ks, kd) pairs or
    particles for ELL's slots) or "scatter" (the CPU); with the number of parameter classes."""
    springs = next(f for f in system.forces if isinstance(f, pd.Springs))
    return f"{springs.walk(system, 'cpu' if cpu else 'cuda')}/{springs.class_count}"


def blocks_per_sm(registers: int, local_bytes: int = 0, block: int = 256) -> int:
    """Resident blocks of ``block`` threads per SM (sm_90: 64 K registers, allocated 256 a warp; 64 warps, 32
    blocks at most) for a kernel of ``registers`` a thread."""
    per_warp = -(-max(registers, 1) * 32 // 256) * 256
    warps = block // 32
    return min(65536 // (per_warp * warps), 64 // warps, 32)


def kernel_stats(system, solver, dt, dev) -> dict:
    """On CUDA: the fused step's registers a thread, local memory [B] a thread and blocks of 256 an SM."""
    if not dev.is_cuda:
        return {}
    try:
        kernel = system.stepper(solver, dt)._step.kernel
        props = wp.get_cuda_kernel_properties(kernel, dev)
    except Exception as exc:  # (a Warp without the query, or a step that is not fused)
        return {"regs": f"n/a ({type(exc).__name__})"}
    regs = int(props["register_count"])
    return {"regs": regs, "local_B": int(props["local_memory_size"]), "blocks_sm": blocks_per_sm(regs)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--sizes", default="256,1024")
    # (the targets' rows first: a run cut short by its time limit keeps them)
    p.add_argument("--colliders",
                   default="none,sphere-grid,sphere,box,mesh,self-contact,mesh-0r,plane,capsule,moving-box,sdf,mesh-64r,sphere-40r,box-40r")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=100, help="steps before timing (compile, settle)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dt", type=float, default=None, help="step [s] (default: 0.5 of the estimated stable step)")
    p.add_argument("--newton", action="store_true", help="also Newton 1.8's particle-shape contact (none, sphere, box)")
    p.add_argument("--quantize", action="store_true",
                   help="round a draped cloth's rest lengths to 120 classes (at most 0.6 %% of a spring's length, "
                        "the prestress left) so its springs run the ELL walk as the flat cloth's: the shape alone")
    p.add_argument("--no-cloth-bare", action="store_true",
                   help="skip the bare step of each draped cloth (its vs_bare): one build and timing fewer per cloth")
    p.add_argument("--ptx", metavar="DIR", default=None,
                   help="no timing: compile each collider's fused step for sm_90 into DIR, print ptxas's registers")
    args = p.parse_args(argv)
    wp.config.quiet = True
    mesh = icosphere(5)  # 20,480 triangles
    kinds = args.colliders.split(",")
    if args.ptx:
        return ptx_report(kinds, mesh, args.ptx, quantize=args.quantize)
    dev = wp.get_device(args.device)
    rows = []
    started = time.perf_counter()
    sizes = [int(s) for s in args.sizes.split(",")]
    bare: dict = {}
    # collider by collider, each at every size (the targets' rows first, at both sizes: a run cut short by
    # its time limit keeps them); the bare step first
    for kind in ["none"] + [k for k in kinds if k != "none"]:
        for size in sizes:
            try:
                row = measure(kind, size, mesh, args, dev, bare)
            except Exception as exc:  # one failing collider must not lose the table: the error goes in its row
                row = dict(size=size, collider=kind, error=f"{type(exc).__name__}: {exc}".replace("\n", " "))
            row["at_s"] = round(time.perf_counter() - started, 1)  # since the start (compiles and builds in it)
            rows.append(row)
            print(rows[-1], flush=True)
    rows.sort(key=lambda r: sizes.index(r["size"]))  # (stable: each size's rows in the order they ran)
    print(f"\nshape collider cost (symplectic Euler, float32, fast path) on {device_name(args.device)}, "
          f"warp {wp.config.version}")
    keys = list(dict.fromkeys(k for r in rows for k in r if k != "error"))
    print("  ".join(f"{k:>12}" for k in keys))
    for r in rows:
        cells = [f"{r[k]:>12.4g}" if isinstance(r.get(k), float) else f"{str(r.get(k, '-')):>12}" for k in keys]
        if "error" in r:
            cells = cells[:2] + [f"failed: {r['error'][:200]}"]
        print("  ".join(cells))


def settled(builder, args, dev):
    """The built system stepped through the warm-up: (system, solver, dt)."""
    system = builder.build(device=args.device)
    system.watchdog_every = 0
    solver = pd.SymplecticEuler()
    dt = args.dt or 0.5 * system.max_stable_dt(solver)
    system.run(solver, dt, args.warmup)
    return system, solver, dt


def on_shape(kind: str, x: np.ndarray, count: int, within: float = 1e-3) -> float:
    """The fraction of the particles (positions ``x`` [count, 3] [m]) within ``within`` [m] of a sphere's or box's
    surface (the sphere's also for the SDF and the mesh, its icosphere's faces within 0.1 % of it); NaN for the
    other shapes and for none."""
    base = shape_of(kind)
    if base in ("sphere", "sdf", "mesh"):
        d = np.linalg.norm(x - np.array([-0.25, -R, 0.0]), axis=1) - R
    elif base == "box":
        q = np.abs(x - np.array([-0.25, -0.5, 0.0])) - np.array([0.25, 0.5, 0.6])
        d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    else:
        return float("nan")
    return float(np.count_nonzero(np.abs(d) < within) / count)


def measure(kind: str, size: int, mesh, args, dev, bare: dict) -> dict:
    """One row of the table: the collider ``kind`` under a size x size cloth, timed; ``bare`` holds the bare
    steps measured so far by (cloth, size) (the flat cloth's: the "none" row)."""
    system, solver, dt = settled(cloth_on(kind, size, mesh, quantize=args.quantize), args, dev)
    x = system.positions()
    contact = float(np.mean(x[:, 0] < 0.0))
    on = on_shape(kind, x, system.particle_count)
    ms = 1e3 * timed(lambda k: system.run(solver, dt, k), args.steps, args.repeats, dev)
    cloth = cloth_of(kind)
    if kind == "none":
        bare[("flat", size)] = ms
    flat = bare.get(("flat", size))
    row = dict(size=size, collider=kind, particles=system.particle_count, dt=dt, in_contact=contact, on_shape=on,
               step_ms=ms, finite=bool(np.isfinite(system.positions()).all()), springs=spring_walk(system, dev.is_cpu))
    if (cloth, size) not in bare and not args.no_cloth_bare:  # the draped cloth's own bare step, once a size
        own, own_solver, own_dt = settled(cloth_on(kind, size, mesh, collider=False, quantize=args.quantize),
                                          args, dev)
        bare[(cloth, size)] = 1e3 * timed(lambda k: own.run(own_solver, own_dt, k), args.steps, args.repeats, dev)
        bare[(cloth, size, "stats")] = kernel_stats(own, own_solver, own_dt, dev)
        del own
    own_ms = bare.get((cloth, size))
    row["cloth_bare_ms"] = own_ms if own_ms else float("nan")
    row["vs_bare"] = ms / own_ms if own_ms else float("nan")  # (the same cloth without the collider)
    row["vs_flat"] = ms / flat if flat else float("nan")  # (the grid cloth's bare step, the "none" row)
    row.update(kernel_stats(system, solver, dt, dev))
    if (cloth, size, "stats") in bare and "regs" in bare[(cloth, size, "stats")]:
        row["cloth_regs"] = bare[(cloth, size, "stats")]["regs"]
    if args.newton:
        row["newton_ms"] = float("nan")
        peer = newton_stepper(system, kind[:-len("-grid")] if kind.endswith("-grid") else kind, mesh,
                              args.device)  # from the same (settled) cloth
        if peer is not None:
            peer(args.warmup, dt)
            row["newton_ms"] = 1e3 * timed(lambda k: peer(k, dt), args.steps, args.repeats, dev)
        row["newton_vs_pd"] = row["newton_ms"] / ms
    return row


def ptx_report(kinds, mesh, out: str, size: int = 64, quantize: bool = False) -> None:
    """Each collider's fused symplectic step compiled for sm_90 (NVRTC, no GPU needed) into ``out``, with the
    GPU's spring walk; printed: the PTX's instructions (all, float64, local memory, branches) and, where
    ``ptxas`` is on PATH, its registers, stack frame and spills, and the blocks of 256 threads an SM holds."""
    from particledyn.fused import compose
    from particledyn.kernels import fused as sk
    from particledyn.kernels.solvers import symplectic

    layouts = dict(pd.Springs.layouts)
    pd.Springs.layouts["cpu"] = pd.Springs.layouts["cuda"]  # (the GPU's walk, composed on the CPU)
    ptxas = shutil.which("ptxas")
    print(f"fused symplectic Euler step, float32, sm_90 (a {size} x {size} cloth's code); ptxas: {ptxas or 'none'}")
    # each draped cloth's own bare step beside its colliders (its springs' walk differs from the flat cloth's)
    runs = [(k, True) for k in kinds]
    for cloth in dict.fromkeys(cloth_of(k) for k in kinds if cloth_of(k) != "flat"):
        first = next(i for i, (k, _) in enumerate(runs) if cloth_of(k) == cloth)
        runs.insert(first, ({"sphere": "sphere", "capsule": "capsule"}[cloth], False))
    try:
        for kind, collider in runs:
            system = cloth_on(kind, size, mesh, collider, quantize).build(device="cpu")
            ev = sk.Evaluation(compose(system), system.precision, cpu=False)
            cap = ev.comp.max_registers if collider else 0  # (the step responds: the shape's cap, if any)
            kernel = symplectic.make_symplectic_euler_step(ev)
            name = kind if collider else f"none ({cloth_of(kind)} cloth)"
            folder = os.path.join(out, kind if collider else f"none-{cloth_of(kind)}-cloth")
            shutil.rmtree(folder, ignore_errors=True)
            wp.compile_aot_module(kernel.module, arch=90, module_dir=folder, use_ptx=True)
            path = next(os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs if f.endswith(".ptx"))
            text = open(path).read()
            lines = [ln.strip() for ln in text.splitlines()]
            code = [ln for ln in lines if ln and ";" in ln and not ln.startswith(("//", ".", "{", "}", "$", ")", "("))]
            row = dict(collider=name, springs=spring_walk(system, False), ptx=len(code),
                       f64=sum(".f64" in ln for ln in code), local=sum(".local" in ln for ln in code),
                       branches=sum(bool(re.match(r"(@!?%p\d+ )?bra", ln)) for ln in code))
            if ptxas:
                row.update(ptxas_info(ptxas, path, text, cap))
            print("  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    finally:
        pd.Springs.layouts.update(layouts)


def ptxas_info(ptxas: str, path: str, text: str, cap: int) -> dict:
    """ptxas -v on the PTX at ``path`` (its .version lowered to what an older ptxas takes): registers, stack
    frame [B], spill stores [B], blocks of 256 threads an SM."""
    cmd = [ptxas, "-arch=sm_90", "-v", path, "-o", os.devnull] + ([f"-maxrregcount={cap}"] if cap else [])
    got = subprocess.run(cmd, capture_output=True, text=True)
    newest = re.search(r"current version is '([\d.]+)'", got.stderr)
    if got.returncode and newest:
        lowered = path[:-4] + ".lowered.ptx"
        open(lowered, "w").write(re.sub(r"^\.version [\d.]+", f".version {newest.group(1)}", text, count=1,
                                        flags=re.M))
        got = subprocess.run(cmd[:3] + [lowered] + cmd[4:], capture_output=True, text=True)
    regs = re.findall(r"Used (\d+) registers", got.stderr)
    frame = re.findall(r"(\d+) bytes stack frame, (\d+) bytes spill stores", got.stderr)
    if not regs:
        return {"ptxas": got.stderr.strip()[-200:]}
    return {"regs": int(regs[0]), "stack_B": int(frame[0][0]), "spill_B": int(frame[0][1]),
            "blocks_sm": blocks_per_sm(int(regs[0]))}


if __name__ == "__main__":
    main()
