"""Peer benchmark on the stiff job: 2 s of the hanging cloth, particledyn against NVIDIA Newton 1.8.

For each ``--sizes`` N, in one process on one ``--device``, the same hanging cloth (1 m square,
0.25 kg, horizontal at y = 1.5 m, its two corners at z = -0.5 m fixed, N x N particles) in two
materials: ``matched`` (ours: the built-in scene, stretch modulus Y = 200 N/m; Newton:
``tri_ke = tri_ka = 75``, a 2-D modulus of about 190 N/m) and ``newton`` (Newton's own
``tri_ke = tri_ka = 1e4``; ours at the same ratio, Y = 200 * 1e4 / 75 N/m). Rows:

- ``particledyn``: what ``particledyn run hanging-cloth --size N`` picks (``scenes.choose``, the
  function the command line calls), timed as the command line times it: the first step alone
  (Warp compile or load, multigrid set-up, graph capture), then the rest; CG iterations per step
  read after each step.
- ``newton-vbd``: ``ModelBuilder.add_cloth_grid`` (dim_x = dim_y = N - 1, cell 1 / (N - 1) m,
  0.25 / N^2 kg a particle, tri_kd = 1e-5, edge_ke = 1, rotated into our plane), fixed as
  ``--setups`` says (``corners``: the two corners made kinematic, zero mass and not active, as
  ``add_cloth_grid``'s ``fix_*`` does; ``edge``: ``fix_left=True``, the edge x = -0.5 m, as Newton's
  cloth examples hang; ours then nailed along the same edge), ``builder.color()``,
  ``SolverVBD(model, iterations=10)``, 10 substeps a 1/60 s frame, a frame replayed from a CUDA
  graph (eager on the CPU). Its model build (Python loops, colouring, finalize) is reported apart.
  ``--cases edge:newton`` is Newton's cloth as timed beside the stiff-cloth targets (fix_left,
  tri_ke = tri_ka = 1e4).
- ``newton-semi-implicit``: ``SolverSemiImplicit`` (triangle contact off) on the same model at its
  stable step: the largest frame / 2^k that stays finite, within 10 m of the origin and below
  50 m/s, searched up from frame / N (stable at N = 16 .. 64 over 0.25 s; 8x that for ``newton``).
  Where the whole duration would take longer than ``--max-semi-implicit-s`` the stepping time is
  projected from the steps run (marked ``~``; no error).

Errors: the RMS distance of the particles at t = duration from each solver's own fine reference,
over the cloth's size (1 m): ours against Verlet at 0.8 of its estimated stable step or a quarter
of its tested step, the smaller (float32, the fast path; skipped beyond ``--ref-max-steps``
steps), VBD against VBD at ``--ref-refine`` times the substeps, semi-implicit against itself at
1 / ``--ref-refine`` of its step; Newton references predicted to take more than ``--ref-max-s``
are skipped; a run or reference that blows up (not finite or beyond 10 m) is a note on its row,
not the end of the benchmark. At ``--check-sizes`` (default: the first size; 0: none) each ``matched`` reference
is run again at half its step: ``ref error`` is how far the two are apart (the
reference's own error; the cloth folds as it swings through, which amplifies small differences:
Verlet against Verlet at half the step, or float32 against float64, differ by about 1.5e-2 at
t = 2 s at N = 64, 1e-5 at t = 0.5 s). ``VBD / this`` is Newton VBD's stepping time over this
row's (same size, same material): above 1 this row is faster.

    python benchmarks/stiff_peer.py --device cuda:0 --sizes 256,512,1024
    python benchmarks/stiff_peer.py --device cuda:0 --sizes 256,512,1024 --cases edge:newton,corners:matched
    python benchmarks/stiff_peer.py --sizes 64 --duration 0.5        # CPU (Warp's CPU kernels are serial)
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import warp as wp

import particledyn as pd
from particledyn import scenes
from particledyn.bench import device_name
from particledyn.precision import resolve_device
from particledyn.forces import Drag, Gravity
from particledyn.forces.gravity import GRAVITY
from particledyn.scenes.cloth import add_cloth, hanging_cloth

FRAME_DT = 1.0 / 60.0
WIDTH = 1.0                       # the cloth's side [m] (the error's scale)
OUR_Y = 200.0                     # the built-in scene's stretch modulus [N/m]
MATCHED_KE = 75.0                 # Newton's tri_ke = tri_ka giving a 2-D modulus near OUR_Y
NEWTON_KE = 1.0e4                 # Newton's own cloth stiffness
MATERIALS = {"matched": (OUR_Y, MATCHED_KE), "newton": (OUR_Y * NEWTON_KE / MATCHED_KE, NEWTON_KE)}
VBD_SUBSTEPS, VBD_ITERATIONS = 10, 10
SETUPS = ("corners", "edge")


def say(text: str) -> None:
    print(text, flush=True)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS particle distance between two (n, 3) position arrays, over the cloth's size."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(a, np.float64) - b) ** 2, axis=1)))) / WIDTH


def sync(device) -> None:
    wp.synchronize_device(device)


# --- particledyn ----------------------------------------------------------------------------------


def our_builder(size: int, material: str, setup: str = "corners"):
    """Our cloth: "corners" the built-in scene (two corners nailed; exactly what the command line runs
    for the matched material), "edge" the same cloth nailed along its edge x = -0.5 m (Newton's
    ``fix_left``)."""
    if setup == "edge":
        b = pd.Builder()
        grid = add_cloth(b, size, width=WIDTH, total_mass=0.25, stretch_stiffness=MATERIALS[material][0],
                         damping_ratio=0.001, origin=(-0.5 * WIDTH, 1.5, -0.5 * WIDTH), where="stiff_peer")
        b.nail(grid[:, 0])
        b.add_force(Gravity(GRAVITY))
        b.add_force(Drag(0.2 * 0.25 / grid.size))
        return b
    if material == "matched":  # exactly the built-in scene the command line runs
        return scenes.get_scene("hanging-cloth").builder(size)
    return hanging_cloth(size, stretch_stiffness=MATERIALS[material][0])


def run_ours(size: int, material: str, device: str, duration: float, setup: str = "corners") -> dict:
    """The chooser's solver and dt for ``duration`` s; set-up = build + first step (compile, load,
    multigrid set-up, capture) beyond an average step; stepping = the steps at their average."""
    scene = scenes.get_scene("hanging-cloth")
    t0 = time.perf_counter()
    system = our_builder(size, material, setup).build(device=device)
    build = time.perf_counter() - t0
    choice = scenes.choose(scene, system, duration=duration)
    solver, dt = choice.solver, float(choice.dt)
    steps = max(1, round(duration / dt))
    counts = hasattr(solver, "last_iterations")
    t0 = time.perf_counter()
    system.run(solver, dt, 1)
    sync(device)
    first = time.perf_counter() - t0
    its = [solver.last_iterations] if counts else []
    t0 = time.perf_counter()
    if counts:  # one step a call, to read each step's iterations (the multigrid solve reads the host anyway)
        for _ in range(steps - 1):
            system.run(solver, dt, 1)
            its.append(solver.last_iterations)
    elif steps > 1:
        system.run(solver, dt, steps - 1)
    sync(device)
    rest = time.perf_counter() - t0
    per_step = rest / (steps - 1) if steps > 1 else first
    name = solver.name + (f" ({choice.preconditioner})" if choice.preconditioner else "")
    return dict(solver="particledyn", method=f"{name}, dt {dt:.3g}", setup_s=build + first - per_step,
                stepping=per_step * steps, steps=steps, dt=dt, x=system.positions(), why=choice.reason,
                its=(float(np.mean(its)), int(max(its))) if its else None)


def our_reference(size: int, material: str, device: str, duration: float, tested_dt: float, refine: float,
                  max_steps: int, setup: str = "corners"):
    """Verlet at 0.8 of its estimated stable step or a quarter of the tested step (the smaller), / refine,
    float32, the fast path; None beyond max_steps."""
    system = our_builder(size, material, setup).build(device=device)
    solver = pd.Verlet()
    dt = min(0.8 * system.max_stable_dt(solver), 0.25 * tested_dt) / refine
    steps = max(1, math.ceil(duration / dt))
    if steps > max_steps:
        return None, f"Verlet reference: {steps:,} steps > --ref-max-steps"
    dt = duration / steps
    system.watchdog_every = 0  # checked once at the end
    system.run(solver, dt, steps)
    x = system.positions()
    if not np.isfinite(x).all():
        raise pd.InstabilityError(f"the Verlet reference at dt = {dt:.3g} s blew up", step=steps, time=duration,
                                  particle=int(np.argmax(~np.isfinite(x).all(1))))
    return x, f"Verlet, {steps:,} steps of {dt:.3g} s"


# --- Newton ---------------------------------------------------------------------------------------


def newton_model(size: int, device: str, setup: str = "corners"):
    """Newton's cloth grid laid over ours (its grid (x, y) -> our (x, z) by a quarter turn about x;
    particle r * N + c is ours), coloured for VBD. ``setup`` "corners": the two corners at
    z = -0.5 m fixed (zero mass, not active: what ``add_cloth_grid``'s ``fix_*`` does to a particle);
    "edge": ``fix_left=True`` (the edge x = -0.5 m fixed, the configuration Newton's cloth examples
    hang by)."""
    import newton

    h = WIDTH / (size - 1)
    b = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    b.add_cloth_grid(pos=wp.vec3(-0.5 * WIDTH, 1.5, -0.5 * WIDTH),
                     rot=wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.5 * math.pi), vel=wp.vec3(0.0, 0.0, 0.0),
                     dim_x=size - 1, dim_y=size - 1, cell_x=h, cell_y=h, mass=0.25 / size**2,
                     tri_ke=MATCHED_KE, tri_ka=MATCHED_KE, tri_kd=1.0e-5, edge_ke=1.0, fix_left=setup == "edge")
    if setup == "corners":
        for i in (0, size - 1):
            b.particle_mass[i] = 0.0
            b.particle_flags[i] = int(b.particle_flags[i]) & ~int(newton.ParticleFlags.ACTIVE)
    b.color()
    model = b.finalize(device=device)
    model.particle_grid = None  # no particle-particle contact
    return model


def set_material(model, material: str) -> None:
    m = model.tri_materials.numpy()
    m[:, 0] = m[:, 1] = MATERIALS[material][1]
    model.tri_materials.assign(m)


class NewtonRun:
    """A Newton solver (``make()``) stepping ``substeps`` steps of dt a call (a CUDA graph of them on
    CUDA), from the model's initial state."""

    def __init__(self, model, make, substeps: int, dt: float, device):
        self.model, self.make, self.substeps, self.dt, self.device = model, make, substeps, dt, device
        self.solver = make()
        self.s0, self.s1 = model.state(), model.state()
        self.graph = None

    def _steps(self) -> None:
        for _ in range(self.substeps):
            self.s0.clear_forces()
            self.solver.step(self.s0, self.s1, None, None, self.dt)
            self.s0, self.s1 = self.s1, self.s0

    def warm(self) -> None:
        """Compile (one call on a solver and states of its own: the solver keeps history), then
        (CUDA) capture the timed solver's call."""
        timed, states = self.solver, (self.s0, self.s1)
        self.solver, self.s0, self.s1 = self.make(), self.model.state(), self.model.state()
        self._steps()
        sync(self.device)
        self.solver, (self.s0, self.s1) = timed, states
        if wp.get_device(self.device).is_cuda and self.substeps % 2 == 0:
            with wp.ScopedCapture(device=self.device) as cap:
                self._steps()
            self.graph = cap.graph

    def advance(self, calls: int) -> None:
        for _ in range(calls):
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._steps()

    def positions(self) -> np.ndarray:
        return self.s0.particle_q.numpy()


def run_vbd(model, device, duration: float, substeps: int) -> tuple[NewtonRun, float, float]:
    import newton

    r = NewtonRun(model, lambda: newton.solvers.SolverVBD(model, iterations=VBD_ITERATIONS), substeps,
                  FRAME_DT / substeps, device)
    t0 = time.perf_counter()
    r.warm()
    warm = time.perf_counter() - t0
    frames = max(1, round(duration / FRAME_DT))
    t0 = time.perf_counter()
    r.advance(frames)
    sync(device)
    return r, warm, time.perf_counter() - t0


def escaped(x: np.ndarray, v: np.ndarray | None = None) -> bool:
    """Not finite, beyond 10 m of the origin, or (given v) faster than 50 m/s (the cloth falls 1.5 m)."""
    return not (np.isfinite(x).all() and np.abs(x).max() < 10.0
                and (v is None or (np.isfinite(v).all() and np.abs(v).max() < 50.0)))


def run_semi_implicit(model, device, duration: float, per_frame: int, budget: float):
    """SolverSemiImplicit at frame / per_frame, doubled until it stays finite; (run, warm s, stepping s,
    steps, per_frame, projected)."""
    import newton

    frames = max(1, round(duration / FRAME_DT))
    for _ in range(6):
        r = NewtonRun(model, lambda: newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False), per_frame,
                      FRAME_DT / per_frame, device)
        t0 = time.perf_counter()
        r.warm()
        warm = time.perf_counter() - t0
        done, t0, blown, projected = 0, time.perf_counter(), False, False
        while done < frames:
            chunk = min(frames - done, max(1, 2 ** min(done, 4)))
            r.advance(chunk)
            done += chunk
            sync(device)
            elapsed = time.perf_counter() - t0
            if escaped(r.positions(), r.s0.particle_qd.numpy()):
                blown = True
                break
            if elapsed / done * frames > budget and done < frames:
                projected = True
                break
        elapsed = time.perf_counter() - t0
        if not blown:
            return r, warm, elapsed / done * frames, frames * per_frame, per_frame, projected
        per_frame *= 2
    raise pd.InstabilityError(f"semi-implicit blew up down to dt = {FRAME_DT / per_frame:.3g} s", step=0, time=0.0,
                              particle=0)


def newton_reference(model, device, duration, solver: str, substeps: int) -> np.ndarray:
    import newton

    def make():
        return (newton.solvers.SolverVBD(model, iterations=VBD_ITERATIONS) if solver == "vbd" else
                newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False))

    r = NewtonRun(model, make, substeps, FRAME_DT / substeps, device)
    r.warm()
    r.advance(max(1, round(duration / FRAME_DT)))
    x = r.positions()
    if escaped(x):
        raise pd.InstabilityError(f"the Newton {solver} reference blew up", step=0, time=duration, particle=0)
    return x


# --- the table ------------------------------------------------------------------------------------


def _reference(what: str, make):
    """``make()`` (a reference run's positions), or (None, a note) where it blew up."""
    try:
        return make(), None
    except pd.InstabilityError as e:
        return None, f"{what} blew up ({str(e).splitlines()[0][:80]})"


def measure(size: int, device: str, args) -> list[dict]:
    """Every row at one size (a list of dicts: size, solver, setup, material, method, setup_s, stepping,
    steps, its, error, ref_error, vbd_ratio, note), each (setup, material) of ``args.cases``."""
    rows, check = [], size in args.check_sizes
    for setup, material in args.cases:
        say(f"[{size}] particledyn, {setup}, {material} ...")
        try:
            r = run_ours(size, material, device, args.duration, setup)
        except pd.InstabilityError as e:
            say(f"[{size}] particledyn {setup} {material}: {str(e).splitlines()[0]}")
            continue
        (ref, what), bad = _reference("the Verlet reference", lambda: our_reference(
            size, material, device, args.duration, r["dt"], 1.0, args.ref_max_steps, setup))
        r["error"] = rms(r["x"], ref) if ref is not None else None
        r["ref_error"] = None
        if check and material == "matched" and ref is not None:
            (ref2, _), _ = _reference("", lambda: our_reference(size, material, device, args.duration, r["dt"], 2.0,
                                                                2 * args.ref_max_steps, setup))
            r["ref_error"] = rms(ref, ref2) if ref2 is not None else None
        if escaped(r["x"]):
            r["error"], bad = None, "blew up (left the 10 m box)"
        r.update(size=size, setup=setup, material=material, note=bad or what)
        rows.append(r)
        say(f"[{size}] particledyn {setup} {material}: {r['method']}, stepping {r['stepping']:.3g} s, error "
            f"{fmt(r['error'])} ({r['note']})")
    if not args.newton:
        return rows
    models = {}
    for setup, material in args.cases:
        if setup not in models:
            say(f"[{size}] building Newton's model ({setup}) ...")
            t0 = time.perf_counter()
            models[setup] = (newton_model(size, device, setup), time.perf_counter() - t0)
            say(f"[{size}] Newton model ({setup}): {models[setup][1]:.3g} s")
        model, build = models[setup]
        set_material(model, material)
        say(f"[{size}] newton-vbd, {setup}, {material} ...")
        run, warm, stepping = run_vbd(model, device, args.duration, VBD_SUBSTEPS)
        x = run.positions()
        ref_sub = VBD_SUBSTEPS * args.ref_refine
        row = dict(size=size, solver="newton-vbd", setup=setup, material=material, setup_s=build + warm,
                   stepping=stepping, method=f"{VBD_SUBSTEPS} substeps x {VBD_ITERATIONS} iterations a frame",
                   steps=round(args.duration / FRAME_DT) * VBD_SUBSTEPS, its=(VBD_ITERATIONS, VBD_ITERATIONS),
                   error=None, ref_error=None,
                   note=f"VBD reference: {ref_sub} substeps a frame; set-up = model build {build:.3g} s (shared by "
                        f"the Newton rows) + compile and capture {warm:.3g} s")
        if escaped(x):
            row["note"] = "blew up (left the 10 m box); " + row["note"]
        elif stepping * args.ref_refine > args.ref_max_s:
            row["note"] = (f"VBD reference ({ref_sub} substeps) would take ~{stepping * args.ref_refine:.3g} s "
                           "> --ref-max-s")
        else:
            ref, bad = _reference(f"the VBD reference ({ref_sub} substeps)",
                                  lambda: newton_reference(model, device, args.duration, "vbd", ref_sub))
            if ref is None:
                row["note"] = bad
            else:
                row["error"] = rms(x, ref)
                if check and material == "matched":
                    ref2, _ = _reference("", lambda: newton_reference(model, device, args.duration, "vbd",
                                                                      2 * ref_sub))
                    row["ref_error"] = rms(ref, ref2) if ref2 is not None else None
        rows.append(row)
        say(f"[{size}] newton-vbd {setup} {material}: stepping {stepping:.3g} s, error {fmt(row['error'])} "
            f"({row['note']})")
        if not args.semi_implicit:
            continue
        say(f"[{size}] newton-semi-implicit, {setup}, {material} ...")
        guess = max(8, 2 ** math.ceil(math.log2(size)))  # stable at 16 .. 64 over 0.25 s
        if material == "newton":
            guess *= 8
        try:
            run, warm, stepping, steps, per_frame, projected = run_semi_implicit(model, device, args.duration, guess,
                                                                                args.max_semi_implicit_s)
        except pd.InstabilityError as e:
            say(f"[{size}] newton-semi-implicit {setup} {material}: {e}")
            continue
        row = dict(size=size, solver="newton-semi-implicit", setup=setup, material=material, setup_s=build + warm,
                   stepping=stepping, projected=projected,
                   method=f"dt = frame / {per_frame} = {FRAME_DT / per_frame:.3g}",
                   steps=steps, its=None, error=None, ref_error=None, note="")
        if projected:
            row["note"] = "stepping projected from the steps run; no error"
        elif stepping * args.ref_refine > args.ref_max_s:
            row["note"] = f"semi-implicit reference would take ~{stepping * args.ref_refine:.3g} s > --ref-max-s"
        else:
            ref_pf = per_frame * args.ref_refine
            ref, bad = _reference("the semi-implicit reference",
                                  lambda: newton_reference(model, device, args.duration, "semi", ref_pf))
            row["note"] = bad or f"semi-implicit reference: dt = frame / {ref_pf}"
            if ref is not None:
                row["error"] = rms(run.positions(), ref)
                if check and material == "matched":
                    ref2, _ = _reference("", lambda: newton_reference(model, device, args.duration, "semi",
                                                                      2 * ref_pf))
                    row["ref_error"] = rms(ref, ref2) if ref2 is not None else None
        rows.append(row)
        say(f"[{size}] newton-semi-implicit {setup} {material}: {row['method']}, stepping "
            f"{'~' if projected else ''}{stepping:.3g} s")
    vbd = {(r["setup"], r["material"]): r["stepping"] for r in rows if r["solver"] == "newton-vbd"}
    for r in rows:
        r["vbd_ratio"] = vbd.get((r["setup"], r["material"]), 0.0) / r["stepping"] if (
            (r["setup"], r["material"]) in vbd) else None
    return rows


def fmt(value, spec=".3g", none="—") -> str:
    return none if value is None else format(value, spec)


def table(rows: list[dict], device: str, duration: float) -> str:
    head = ["size", "solver", "fixed", "material", "method", "set-up s", "stepping s", "steps", "CG its/step (mean/max)",
            "RMS error", "ref error", "VBD / this"]
    lines = [f"{duration:g} s of hanging-cloth on {device_name(device)}, float32, warp {wp.config.version}"
             + (f", newton {__import__('newton').__version__}" if any(r["solver"].startswith("newton") for r in rows)
                else ""), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        its = None if not r.get("its") or r["solver"] != "particledyn" else f"{r['its'][0]:.1f} / {r['its'][1]}"
        if r["solver"] == "newton-vbd":
            its = f"({r['its'][0]} VBD iterations)"
        stepping = ("~" if r.get("projected") else "") + fmt(r["stepping"])
        lines.append("| " + " | ".join([str(r["size"]), r["solver"], r["setup"], r["material"], r["method"],
                                        fmt(r["setup_s"]),
                                        stepping, f"{r['steps']:,}", its or "—", fmt(r["error"]),
                                        fmt(r["ref_error"]), fmt(r.get("vbd_ratio"), ".2f")]) + " |")
    notes = sorted({f"- {r['solver']} {r['setup']} {r['material']} at {r['size']}: {r['note']}" for r in rows
                    if r.get("note")})
    return "\n".join(lines + [""] + notes)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--sizes", default="64,128", help="particles per side, comma-separated")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    p.add_argument("--materials", default="matched,newton", help="matched, newton or both")
    p.add_argument("--setups", default="corners",
                   help="how the cloth hangs: corners (the two corners at z = -0.5 m fixed: the built-in scene), "
                        "edge (the edge x = -0.5 m fixed: Newton's fix_left), or both; each with every material")
    p.add_argument("--cases", default=None,
                   help="instead of --setups x --materials: SETUP:MATERIAL pairs, comma-separated "
                        "(e.g. edge:newton,corners:matched)")
    p.add_argument("--no-semi-implicit", dest="semi_implicit", action="store_false",
                   help="no SolverSemiImplicit rows")
    p.add_argument("--ref-refine", type=int, default=4,
                   help="Newton references: this many times the substeps (VBD) or 1/this of the step (semi-implicit)")
    p.add_argument("--ref-max-steps", type=int, default=1_000_000,
                   help="most Verlet steps for particledyn's reference (beyond: no error)")
    p.add_argument("--ref-max-s", type=float, default=40.0,
                   help="Newton references predicted to take longer than this [s] are skipped (no error)")
    p.add_argument("--check-sizes", default=None,
                   help="sizes whose references are checked at half their step (default: the first size)")
    p.add_argument("--max-semi-implicit-s", type=float, default=20.0,
                   help="semi-implicit runs longer than this [s] are projected from the steps run")
    p.add_argument("--no-newton", dest="newton", action="store_false", help="particledyn's rows only")
    args = p.parse_args(argv)
    wp.config.quiet = True
    try:
        resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"stiff_peer.py: {e}") from None
    sizes = [int(s) for s in args.sizes.split(",")]
    args.check_sizes = [int(s) for s in args.check_sizes.split(",")] if args.check_sizes else sizes[:1]
    args.materials = [m.strip() for m in args.materials.split(",")]
    setups = [m.strip() for m in args.setups.split(",")]
    args.cases = ([tuple(c.strip().split(":", 1)) for c in args.cases.split(",")] if args.cases else
                  [(setup, material) for setup in setups for material in args.materials])
    for case in args.cases:
        if len(case) != 2 or case[0] not in SETUPS or case[1] not in MATERIALS:
            raise SystemExit(f"stiff_peer.py: bad case {':'.join(case)!r} (SETUP:MATERIAL, setups "
                             f"{', '.join(SETUPS)}; materials {', '.join(MATERIALS)})")
    if args.newton:
        try:
            import newton  # noqa: F401
        except ImportError:
            raise SystemExit("stiff_peer.py: newton is not installed (pip install newton==1.8.0, "
                             "or --no-newton)") from None
    rows = []
    for size in sizes:
        rows += measure(size, args.device, args)
        say(table(rows, args.device, args.duration))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
